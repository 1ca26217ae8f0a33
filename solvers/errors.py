"""Solver exceptions (members of the one hierarchy of ``rve.errors``)."""

from rve.errors import ConvergenceError, InputError

__all__ = ["ConvergenceError", "SolverInputError"]


class SolverInputError(InputError):
    """A solver option or input is not valid."""
