"""One error hierarchy for every layer (``rve`` is the bottom layer, so all of them import it here).

::

    VcpmError                          base: ``except VcpmError`` catches everything vcpm raises on purpose
    +-- InputError(ValueError)         bad input: a wrong value, shape, option or file; the message
    |                                  says what was wrong, what was expected and how to fix it
    +-- ConvergenceError(RuntimeError) an iterative method did not reach its tolerance (CG, the
    |                                  grain-boundary balance, self-consistent estimates, dynamics);
    |                                  no result is returned
    +-- GenerationError(ValueError)    a microstructure cannot be generated with the parameters given
                                       (an unreachable packing or hard-core fraction); the message
                                       names what was reached and which parameter to change

Type errors (a value of the wrong type) stay plain ``TypeError``, as in numpy and scipy.
Subclasses per topic (``MaterialError``, ``CalibrationError``, ``PackingError``, ``BalanceError``,
``SceneFileError``, ...) derive from one of these, so callers such as the command line and the
study runner catch the base class and turn it into one line.
"""

from __future__ import annotations

__all__ = ["VcpmError", "InputError", "ConvergenceError", "GenerationError"]


class VcpmError(Exception):
    """Base class of the errors vcpm raises on purpose."""


class InputError(VcpmError, ValueError):
    """An input value, option or file is not valid (the message names it and the fix)."""


class ConvergenceError(VcpmError, RuntimeError):
    """An iterative method did not reach its tolerance; no result is returned.

    The message gives what was reached (residual, iterations) and what to change.
    """


class GenerationError(VcpmError, ValueError):
    """A requested microstructure cannot be generated (e.g. an unreachable packing fraction)."""
