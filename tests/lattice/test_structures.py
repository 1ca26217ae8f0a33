"""Lattice structures: neighbour shells, direction groups and volumetric cells."""

import numpy as np
import pytest

from lattice.structures import get_structure

# (structure, shells) -> neighbours per shell, from the geometry of each lattice
COORDINATION = {("sc", 2): [6, 12], ("bcc", 2): [8, 6], ("fcc", 2): [12, 6], ("square", 2): [4, 4],
                ("hex", 4): [6, 6, 6, 12]}
LENGTHS = {"sc": [1, np.sqrt(2)], "bcc": [np.sqrt(3) / 2, 1], "fcc": [1 / np.sqrt(2), 1], "square": [1, np.sqrt(2)],
           "hex": [1, np.sqrt(3), 2, np.sqrt(7)]}


@pytest.mark.parametrize("name, shells", sorted(COORDINATION))
def test_shells_have_the_known_coordination_and_lengths(name, shells):
    st = get_structure(name, shells)
    assert np.bincount(st.shell).tolist() == COORDINATION[(name, shells)]
    np.testing.assert_allclose(st.shell_lengths(), LENGTHS[name][:shells], rtol=1e-12)
    assert st.nn_distance == pytest.approx(LENGTHS[name][0])


@pytest.mark.parametrize("name, shells", sorted(COORDINATION))
def test_direction_groups_pair_opposite_vectors_and_cells_are_rotation_orbits(name, shells):
    st = get_structure(name, shells)
    for g in range(st.n_groups):
        v = st.vectors[st.group == g]
        assert v.shape[0] == 2 and np.allclose(v[0], -v[1])
    np.testing.assert_array_equal(st.group[st.half], np.arange(st.n_groups))
    # every volumetric cell lies inside one shell and is closed under v -> -v
    for c in range(st.n_vcells):
        inc = st.vcell == c
        assert np.unique(st.shell[inc]).size == 1
        v = st.vectors[inc]
        for x in v:
            assert np.any(np.all(np.isclose(v, -x), axis=1))
    if name == "hex" and shells == 4:
        assert np.bincount(st.vcell).tolist() == [6, 6, 6, 6, 6]  # two chiral cells in the 4th shell
    else:
        np.testing.assert_array_equal(st.vcell, st.shell)


def test_group_of_directions_finds_groups_and_rejects_others():
    st = get_structure("bcc")
    n = st.vectors / np.linalg.norm(st.vectors, axis=1)[:, None]
    np.testing.assert_array_equal(st.group_of_directions(n), st.group)
    assert st.group_of_directions(np.array([[1.0, 0.3, 0.0]]) / np.hypot(1, 0.3))[0] == -1


@pytest.mark.parametrize("bad, err, match", [("hcp", ValueError, "must be one of"), (("bcc", 5), ValueError, "between 1 and 4"),
                                             (("bcc", 1.5), TypeError, "`shells` must be an integer")])
def test_bad_structures_are_refused(bad, err, match):
    args = bad if isinstance(bad, tuple) else (bad,)
    with pytest.raises(err, match=match):
        get_structure(*args)


def test_new_shells_are_the_next_cubic_shells():
    """bcc 3rd / 4th shells <110> (a sqrt 2) and <311>/2 (a sqrt(11)/2): 12 and 24 vectors; fcc 3rd
    <211>/2 (a sqrt(6)/2): 24 vectors (the shells calibrate_directions needs)."""
    bcc = get_structure("bcc", 4)
    assert np.bincount(bcc.shell).tolist() == [8, 6, 12, 24]
    assert np.allclose(bcc.shell_lengths(), [np.sqrt(3) / 2, 1.0, np.sqrt(2), np.sqrt(11) / 2])
    fcc = get_structure("fcc", 3)
    assert np.bincount(fcc.shell).tolist() == [12, 6, 24]
    assert np.allclose(fcc.shell_lengths(), [1 / np.sqrt(2), 1.0, np.sqrt(6) / 2])


@pytest.mark.parametrize("shells", [2.0, True, np.bool_(True), "2", 1.5])
def test_shells_of_another_type_are_refused_even_when_an_equal_count_is_cached(shells):
    """lru_cache keys compare with ==: 2.0 and True used to hit the cached 2- and 1-shell entries."""
    get_structure("bcc", 1), get_structure("bcc", 2)
    with pytest.raises(TypeError, match="`shells` must be an integer"):
        get_structure("bcc", shells)
    assert get_structure("bcc", np.int64(2)) is get_structure("bcc", 2)
