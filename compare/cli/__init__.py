"""The ``compare`` command line: one module per command group, the rich console output, and the option helpers.

Every command of the project lives here, the learned layer's ``train`` and ``dataset`` included:
they combine layers (a dataset build runs on the executors), and the library layers below never
import click or rich.
"""
