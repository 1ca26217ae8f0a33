"""Scene files refuse typos, missing keys and wrong types with one SceneFileError naming the key."""

import inspect
import json
import re

import numpy as np
import pytest

import lattice
import rve
import solvers
from studies.scenefile import SceneFileError, lattice_keys, load_scene_file, solve_keys

from .scenefiles import SCENE_TYPES, labels_file, valid_scene, write_scene


@pytest.mark.parametrize("fmt", ["toml", "json"])
@pytest.mark.parametrize("kind", SCENE_TYPES)
def test_valid_files_of_every_type_load(tmp_path, kind, fmt):
    labels_file(tmp_path)
    scene, disc, solve = load_scene_file(write_scene(tmp_path, valid_scene(kind), fmt))
    assert scene.kind == kind
    assert disc == {"structure": "sc" if kind == "laminate" else "bcc", "cells": 6 if kind == "polycrystal" else 4}
    assert solve == {"only": None}


@pytest.mark.parametrize("section, hint", [("latice", "Did you mean [lattice]?"), ("solver", "Did you mean [solve]?"),
                                           ("material", "Did you mean [materials]?")])
def test_misspelled_sections_are_refused_with_a_suggestion(tmp_path, section, hint):
    data = valid_scene("homogeneous")
    data[section] = data.pop("lattice") if section == "latice" else {"x": 1}
    with pytest.raises(SceneFileError, match=re.escape(f"unknown section [{section}]. {hint}")):
        load_scene_file(write_scene(tmp_path, data))


def test_top_level_keys_outside_a_section_are_refused(tmp_path):
    data = valid_scene("homogeneous")
    data["cells"] = 8  # meant for [lattice]: was silently ignored (default 32 cells)
    with pytest.raises(SceneFileError, match=r"`cells` is outside any section; it is a \[lattice\] key"):
        load_scene_file(write_scene(tmp_path, data))


@pytest.mark.parametrize("section, key, hint", [
    ("lattice", "cell", "cells"), ("lattice", "structur", "structure"), ("lattice", "maxiter", None),
    ("solve", "rtl", "rtol"), ("solve", "zzz", None), ("solve", "cells", None),
])
def test_unknown_lattice_and_solve_keys_are_refused(tmp_path, section, key, hint):
    data = valid_scene("homogeneous")
    data[section][key] = 1
    match = rf"\[{section}\]: unknown key `{key}`\." + (rf" Did you mean `{hint}`\?" if hint else "") + " Valid keys:"
    with pytest.raises(SceneFileError, match=match):
        load_scene_file(write_scene(tmp_path, data))


@pytest.mark.parametrize("kind, key, hint", [
    ("homogeneous", "materal", "material"), ("laminate", "normals", "normal"), ("voxels", "voxelsize", "voxel_size"),
    ("spheres", "volume_fractions", "volume_fraction"), ("spheres", "inclusions", "inclusion"),
    ("polycrystal", "n_grain", "n_grains"), ("polycrystal", "hardcore", "hard_core"),
])
def test_unknown_scene_keys_are_refused_per_type(tmp_path, kind, key, hint):
    labels_file(tmp_path)
    data = valid_scene(kind)
    data["scene"][key] = 1
    with pytest.raises(SceneFileError, match=rf"\[scene\] \({kind}\): unknown key `{key}`\. Did you mean `{hint}`\?"):
        load_scene_file(write_scene(tmp_path, data))


def test_unknown_material_keys_are_refused(tmp_path):
    data = valid_scene("homogeneous")
    data["materials"]["a"] = {"type": "isotropic", "E": 70e9, "nu": 0.3, "rho": 2700}
    with pytest.raises(SceneFileError, match=r"\[materials\] `a` \(isotropic\): unknown key `rho`.*Valid keys: E, nu, density"):
        load_scene_file(write_scene(tmp_path, data))
    data["materials"]["a"] = {"type": "isotropc", "E": 70e9, "nu": 0.3}
    with pytest.raises(SceneFileError, match="Did you mean 'isotropic'"):
        load_scene_file(write_scene(tmp_path, data))


def test_library_materials_and_densities(tmp_path):
    data = valid_scene("homogeneous")
    data["materials"]["a"] = "Cu"
    scene, _, _ = load_scene_file(write_scene(tmp_path, data))
    assert scene.phases[0].material == rve.material("Cu") and scene.phases[0].material.density == 8960.0
    data["materials"]["a"] = {"type": "isotropic", "E": 70e9, "nu": 0.3, "density": 2700.0}
    scene, _, _ = load_scene_file(write_scene(tmp_path, data))
    assert scene.phases[0].material.density == 2700.0
    data["materials"]["a"] = "Copper"
    with pytest.raises(SceneFileError, match=r"\[materials\] `a`: .*Cu"):
        load_scene_file(write_scene(tmp_path, data))
    data["materials"]["a"] = {"type": "isotropic", "E": 70e9, "nu": 0.3, "density": -1.0}
    with pytest.raises(SceneFileError, match="density"):
        load_scene_file(write_scene(tmp_path, data))


def test_lattice_and_solve_keys_are_exactly_the_function_arguments():
    assert set(lattice_keys()) == set(inspect.signature(lattice.discretize).parameters) - {"scene"}
    assert set(solve_keys()) == set(inspect.signature(solvers.homogenize).parameters) - {"model"}


def test_every_accepted_lattice_key_is_taken_by_discretize(tmp_path):
    """All keys (with the defaults of the signature) pass through the loader into discretize."""
    data = valid_scene("polycrystal")
    data["lattice"] = {k: p.default for k, p in lattice_keys().items() if p.default is not None}
    data["lattice"]["cells"] = 6
    scene, disc, _ = load_scene_file(write_scene(tmp_path, data))
    model = lattice.discretize(scene, **disc)
    assert model.info["cells"] == 6


def test_spheres_without_inclusion_are_refused_and_void_is_explicit(tmp_path):
    data = valid_scene("spheres")
    del data["scene"]["inclusion"]  # was: silently a porous composite
    with pytest.raises(SceneFileError, match=r'needs the key\(s\) `inclusion` \(use inclusion = "void" for pores\)'):
        load_scene_file(write_scene(tmp_path, data))
    data["scene"]["inclusion"] = "void"
    scene, _, _ = load_scene_file(write_scene(tmp_path, data))
    assert scene.phases[1] is None and scene.phases[0] is not None
    data["scene"]["inclusion"] = ["b", "void"]
    scene, _, _ = load_scene_file(write_scene(tmp_path, data))
    assert scene.phases[1] is not None and scene.phases[2] is None


def test_null_is_refused_in_json(tmp_path):
    data = valid_scene("spheres")
    data["scene"]["inclusion"] = None
    with pytest.raises(SceneFileError, match="`inclusion` is null; leave the key out"):
        load_scene_file(write_scene(tmp_path, data, "json"))


def test_materials_must_be_a_table_and_a_list(tmp_path):
    labels_file(tmp_path)
    data = valid_scene("voxels")
    data["scene"]["materials"] = 5
    with pytest.raises(SceneFileError, match="`materials` must be a non-empty list of material names; got 5"):
        load_scene_file(write_scene(tmp_path, data))
    data = valid_scene("homogeneous")
    data["materials"] = 5
    with pytest.raises(SceneFileError, match=r"\[materials\] must be a table of named materials; got int 5"):
        load_scene_file(write_scene(tmp_path, data, "json"))
    data = valid_scene("homogeneous")
    data["materials"]["a"] = 5
    with pytest.raises(SceneFileError, match=r"\[materials\] `a` must be a table"):
        load_scene_file(write_scene(tmp_path, data))


@pytest.mark.parametrize("plies, match", [
    ([[]], r"`plies\[0\]` must be \[material, thickness_fraction\]"),
    ([], "`plies` must be a non-empty list"),
    ("a", "`plies` must be a non-empty list"),
    ([[5, 1.0]], r"`plies\[0\]` must name a material"),
    ([["a", "0.5"], ["a", 0.5]], r"`plies\[0\] thickness fraction` must be a real number; got str"),
    ([["a", 0.5, True], ["a", 0.5]], r"`plies\[0\] angle_deg` must be a real number; got bool"),
    ([["a", 0.5, "nan"], ["a", 0.5]], r"`plies\[0\] angle_deg` must be a real number"),
])
def test_bad_plies_name_the_ply(tmp_path, plies, match):
    data = valid_scene("laminate")
    data["scene"]["plies"] = plies
    with pytest.raises(SceneFileError, match=match):
        load_scene_file(write_scene(tmp_path, data))


def test_missing_plies_and_labels_are_refused(tmp_path):
    data = valid_scene("laminate")
    del data["scene"]["plies"]
    with pytest.raises(SceneFileError, match=r"\[scene\] \(laminate\) needs the key\(s\) `plies`"):
        load_scene_file(write_scene(tmp_path, data))
    data = valid_scene("voxels")
    del data["scene"]["labels"]
    with pytest.raises(SceneFileError, match=r"\[scene\] \(voxels\) needs the key\(s\) `labels`"):
        load_scene_file(write_scene(tmp_path, data))


@pytest.mark.parametrize("name", ["missing.npy", "missing.tif"])
def test_missing_label_images_are_refused(tmp_path, name):
    data = valid_scene("voxels")
    data["scene"]["labels"] = name
    with pytest.raises(SceneFileError, match=rf"`labels` file .*{name}' does not exist"):
        load_scene_file(write_scene(tmp_path, data))


def test_unreadable_and_misnamed_label_images_are_refused(tmp_path):
    (tmp_path / "bad.npy").write_text("not an array")
    data = valid_scene("voxels")
    data["scene"]["labels"] = "bad.npy"
    with pytest.raises(SceneFileError, match="`labels` file .* cannot be read"):
        load_scene_file(write_scene(tmp_path, data))
    data["scene"]["labels"] = "labels.csv"
    with pytest.raises(SceneFileError, match="`labels` must end in .npy"):
        load_scene_file(write_scene(tmp_path, data))
    np.save(tmp_path / "empty.npy", np.zeros((0, 4, 4), dtype=np.int64))
    data["scene"]["labels"] = "empty.npy"
    with pytest.raises(SceneFileError, match="`labels` must contain at least one voxel"):
        load_scene_file(write_scene(tmp_path, data))


def test_tif_labels_load(tmp_path):
    from skimage import io as skio

    img = np.zeros((6, 6), dtype=np.uint8)
    img[:3] = 1
    skio.imsave(tmp_path / "img.tif", img, check_contrast=False)
    data = valid_scene("voxels")
    data["scene"]["labels"] = "img.tif"
    scene, _, _ = load_scene_file(write_scene(tmp_path, data))
    assert scene.dim == 2 and np.array_equal(scene.labels, img)


def test_directory_and_bad_syntax_are_refused(tmp_path):
    (tmp_path / "dir.toml").mkdir()
    with pytest.raises(SceneFileError, match="is a directory"):
        load_scene_file(tmp_path / "dir.toml")
    (tmp_path / "bad.toml").write_text("[scene\ntype = ")
    with pytest.raises(SceneFileError, match="is not valid TOML"):
        load_scene_file(tmp_path / "bad.toml")
    (tmp_path / "bad.json").write_text("[1, 2]")
    with pytest.raises(SceneFileError, match="must hold a table of sections"):
        load_scene_file(tmp_path / "bad.json")
    (tmp_path / "bin.toml").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(SceneFileError, match="is not UTF-8 text"):
        load_scene_file(tmp_path / "bin.toml")
    (tmp_path / "scene.yaml").write_text("a: 1")
    with pytest.raises(SceneFileError, match="must end in .toml or .json"):
        load_scene_file(tmp_path / "scene.yaml")


@pytest.mark.parametrize("section, key, value, match", [
    ("lattice", "cells", "8", "`cells` must be int; got str '8'"),
    ("lattice", "cells", 8.0, "`cells` must be int; got float 8.0"),
    ("lattice", "check_stability", 1, "`check_stability` must be bool; got int 1"),
    ("lattice", "max_memory", True, "`max_memory` must be float; got bool True"),
    ("solve", "rtol", "1e-6", "`rtol` must be float; got str '1e-6'"),
    ("solve", "maxiter", 1.5, "`maxiter` must be int; got float 1.5"),
    ("solve", "bc", ["periodic"], "`bc` must be str; got list"),
])
def test_lattice_and_solve_values_are_type_checked(tmp_path, section, key, value, match):
    data = valid_scene("homogeneous")
    data[section][key] = value
    with pytest.raises(SceneFileError, match=rf"\[{section}\]: {match}"):
        load_scene_file(write_scene(tmp_path, data))


def test_material_names_are_checked_with_a_suggestion(tmp_path):
    data = valid_scene("spheres")
    data["scene"]["matrix"] = "aa"
    with pytest.raises(SceneFileError, match=r"`matrix` names material 'aa', which is not in \[materials\]"):
        load_scene_file(write_scene(tmp_path, data))
    data = valid_scene("homogeneous")
    data["materials"]["void"] = data["materials"]["a"]
    with pytest.raises(SceneFileError, match="'void' is reserved"):
        load_scene_file(write_scene(tmp_path, data))


def test_constructor_errors_keep_their_message_and_name_file_and_section(tmp_path):
    data = valid_scene("polycrystal")
    data["scene"]["n_grains"] = "eight"
    path = write_scene(tmp_path, data)
    with pytest.raises(SceneFileError, match=r"scene.toml: \[scene\] \(polycrystal\): `n_grains` must be a positive integer"):
        load_scene_file(path)


def test_toml_and_json_give_the_same_scene(tmp_path):
    data = valid_scene("laminate")
    a, _, _ = load_scene_file(write_scene(tmp_path, data, "toml"))
    b, _, _ = load_scene_file(write_scene(tmp_path, json.loads(json.dumps(data)), "json"))
    assert np.array_equal(a.angles, b.angles) and np.array_equal(a.fractions, b.fractions)
    assert np.allclose(rve.bounds(a)["C_exact"], rve.bounds(b)["C_exact"], rtol=0, atol=0)


def test_option_objects_pass_as_tables_and_state_objects_are_refused(tmp_path):
    data = valid_scene("polycrystal")
    data["lattice"]["boundaries"] = {"rule": "min"}
    scene, disc, _ = load_scene_file(write_scene(tmp_path, data))
    assert disc["boundaries"] == {"rule": "min"}
    assert lattice.discretize(scene, **disc).info["gb_rule"] == "min"
    data = valid_scene("homogeneous")
    data["solve"]["bonds"] = [1, 2]
    with pytest.raises(SceneFileError, match=r"\[solve\]: `bonds` must be BondState; got list"):
        load_scene_file(write_scene(tmp_path, data))


def test_a_study_file_given_as_a_scene_says_to_run_vcpm_sweep():
    from studies.scenefile import SceneFileError, load_scene_file

    with pytest.raises(SceneFileError, match="is a study file.*vcpm sweep"):
        load_scene_file("examples/strength_study.toml")


@pytest.mark.parametrize("name", ["dynamics_kalthoff", "dynamics_notched_plate", "dynamics_branching"])
def test_a_dynamics_file_given_as_a_scene_says_to_run_vcpm_dynamics(name):
    from studies.scenefile import SceneFileError, load_scene_file

    with pytest.raises(SceneFileError, match=r"is a dynamics file.*vcpm dynamics FILE"):
        load_scene_file(f"examples/{name}.toml")
