"""Learned planners: expert datasets, networks, training, and the planners built on them.

They join the planner registry through the ``roverbench.planners`` entry points,
like any third-party plugin; this layer may import ``terrain`` and ``planners``.
"""
