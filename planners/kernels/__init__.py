"""Compiled search kernels (numba, cached on disk), one module per algorithm, and the loop that drives them.

:mod:`.drive` runs a resumable kernel under a :class:`~planners.plan.Budget`;
:mod:`.frontier` and :mod:`.heap` are the two heaps the searches share.
"""
