"""Checkpoints of ``solvers.dynamics``: a ``DynamicsState`` to an ``.npz`` file and back (no pickles).

``save_state(state, model, path)`` writes the state's arrays and scalars with a fingerprint of the
model (particle and bond counts, a digest of the bond list and the bond vectors), atomically
(temporary file and rename, as ``lattice.io.save_h5``); ``load_state(path, model)`` reads it back
and refuses a file written for another model. ``solvers.dynamics.run(..., start=load_state(...))``
continues the run bit for bit.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from lattice.io import _write_atomically
from lattice.model import ParticleModel
from rve.errors import InputError

from .dynamics import DynamicsState

__all__ = ["save_state", "load_state", "CheckpointError", "STATE_FORMAT"]

#: ``format`` entry of a state file; ``load_state`` refuses any other.
STATE_FORMAT = "vcpm.DynamicsState/1"
_ARRAYS = ("u", "v", "accel", "force", "broken_at", "macro_strain", "macro_stress")
_SCALARS = ("step", "time", "kinetic", "strain", "invariant")


class CheckpointError(InputError):
    """A state file that cannot be used: missing, not a state file, or written for another model."""


def _fingerprint(model: ParticleModel) -> str:
    h = hashlib.sha256()
    for a in (model.bonds, model.vectors):
        h.update(np.ascontiguousarray(a).tobytes())
    return f"{model.n_particles}:{model.n_bonds}:{model.dim}:{h.hexdigest()}"


def save_state(state: DynamicsState, model: ParticleModel, path, extra: dict | None = None) -> Path:
    """Write ``state`` (of ``model``) to ``path`` (.npz; the directory must exist). Returns the path.

    ``extra``: more arrays to store beside the state (``{name: array}``, no pickles; e.g. the time
    series of a driver), read back with ``numpy.load``; their names must differ from the state's."""
    if not isinstance(state, DynamicsState):
        raise TypeError(f"`state` must be a solvers.dynamics.DynamicsState; got {type(state).__name__}.")
    if not isinstance(model, ParticleModel):
        raise TypeError(f"`model` must be a ParticleModel; got {type(model).__name__}.")
    path = Path(path)
    if path.suffix != ".npz" or not path.parent.is_dir():
        raise CheckpointError(f"`path` must be an .npz file in an existing directory; got {str(path)!r}.")
    data = {k: getattr(state, k) for k in _ARRAYS if getattr(state, k) is not None}
    data.update({k: np.asarray(getattr(state, k)) for k in _SCALARS})
    data.update(format=np.asarray(STATE_FORMAT), model=np.asarray(_fingerprint(model)))
    for name, value in (extra or {}).items():
        if name in data or name in _ARRAYS:
            raise CheckpointError(f"`extra` must not use the name {name!r} of a state entry; rename it.")
        data[name] = np.asarray(value)
    return _write_atomically(path, lambda tmp: np.savez(tmp, **data))


def load_state(path, model: ParticleModel) -> DynamicsState:
    """The ``DynamicsState`` stored in ``path`` by :func:`save_state` for ``model``."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"`path` {str(path)!r} is not a file.")
    try:
        with np.load(path, allow_pickle=False) as f:
            data = {k: f[k] for k in f.files}
    except (OSError, ValueError) as err:
        raise CheckpointError(f"`path` {str(path)!r} is not a state file of solvers.dynamics ({err}).") from None
    if str(data.get("format", "")) != STATE_FORMAT:
        raise CheckpointError(f"`path` {str(path)!r} is not a {STATE_FORMAT} file.")
    if str(data["model"]) != _fingerprint(model):
        raise CheckpointError(f"`path` {str(path)!r} holds the state of another model (particles, bonds or bond "
                              "vectors differ); pass the model it was written for.")
    scalars = {k: data[k].item() for k in _SCALARS}
    arrays = {k: data.get(k) for k in _ARRAYS}
    return DynamicsState(**arrays, step=int(scalars["step"]), time=float(scalars["time"]),
                         kinetic=float(scalars["kinetic"]), strain=float(scalars["strain"]),
                         invariant=float(scalars["invariant"]))
