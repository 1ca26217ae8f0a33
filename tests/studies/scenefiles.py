"""Helpers for scene-file tests: a small TOML writer and valid scene files of every type."""

from __future__ import annotations

import copy
import json
import math
import os
import re
from pathlib import Path

import numpy as np

_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def _key(k: str) -> str:
    return k if _BARE.match(k) else json.dumps(k)


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # a TOML basic string for the ASCII text used here
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"no TOML form for {type(v).__name__}")


def dump_toml(data: dict) -> str:
    """TOML text of ``{section: {key: value}}`` (non-table top-level values first, as TOML needs)."""
    lines = [f"{_key(k)} = {_value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for name, table in data.items():
        if isinstance(table, dict):
            lines.append(f"[{_key(name)}]")
            lines += [f"{_key(k)} = {_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


def write_scene(directory: Path, data: dict, fmt: str = "toml", name: str = "scene") -> Path:
    path = Path(directory) / f"{name}.{fmt}"
    path.write_text(dump_toml(data) if fmt == "toml" else json.dumps(data))
    return path


ISO_A = {"type": "isotropic", "E": 70e9, "nu": 0.3}
ISO_B = {"type": "isotropic", "E": 450e9, "nu": 0.17}
W = {"type": "cubic", "C11": 522.4e9, "C12": 204.4e9, "C44": 160.6e9}


def labels_file(directory: Path, name: str = "labels.npy") -> Path:
    img = np.zeros((4, 4, 4), dtype=np.int64)
    img[:2] = 1
    path = Path(directory) / name
    np.save(path, img)
    return path


def valid_scene(kind: str) -> dict:
    """A small valid scene file (dict) of type ``kind``; voxels need ``labels_file`` in its directory."""
    scenes = {
        "homogeneous": {"type": "homogeneous", "material": "a"},
        "laminate": {"type": "laminate", "plies": [["a", 0.5, 0.0], ["b", 0.5, 30.0]], "normal": "z"},
        "voxels": {"type": "voxels", "labels": "labels.npy", "materials": ["a", "b"]},
        "spheres": {"type": "spheres", "volume_fraction": 0.2, "n": 4, "matrix": "a", "inclusion": "b",
                    "seed": 0, "mc_sweeps": 10},
        "polycrystal": {"type": "polycrystal", "n_grains": 3, "crystal": "W", "seed": 1},
    }
    structure = {"laminate": "sc"}.get(kind, "bcc")
    return copy.deepcopy({
        "materials": {"a": ISO_A, "b": ISO_B, "W": W},
        "scene": scenes[kind],
        # a 3D cubic polycrystal is on the global lattice, whose 4-shell bonds need 5 cells or more
        "lattice": {"structure": structure, "cells": 6 if kind == "polycrystal" else 4},
        "solve": {"only": "full"},
    })


SCENE_TYPES = ("homogeneous", "laminate", "voxels", "spheres", "polycrystal")


def unwritable_dir(tmp_path: Path) -> Path:
    """A directory where no file can be created (for root, whom permission bits do not stop: /sys)."""
    if os.geteuid() == 0:
        return Path("/sys")
    d = Path(tmp_path) / "ro"
    d.mkdir()
    d.chmod(0o500)
    return d
