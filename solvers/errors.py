"""Solver exceptions (members of the one hierarchy of ``rve.errors``)."""

from rve.errors import InputError

__all__ = ["SolverInputError"]


class SolverInputError(InputError):
    """A solver option or input is not valid."""
