"""Multi-immersion segmentation as a labelling (issue 21): alpha-expansion against
known optima, the minimum region area, the crease preference, and any placement
of the model (the directions relative to the placed model)."""
import itertools

import numpy as np
import pytest

from fabsim.sim.errors import InputError
from fabsim.sim.hydrographics.dip_stretch import dip_pose
from fabsim.sim.hydrographics.inputs import MultiImmersionInputs, parse_direction
from fabsim.sim.hydrographics.multi_immersion import vertex_regions
from fabsim.sim.hydrographics.region_islands import merge_small_regions, region_report, regions_of
from fabsim.sim.hydrographics.region_labelling import (alpha_expansion, data_costs, face_adjacency,
                                                       labelling_energy, seam_costs)
from fabsim.sim.model_io import rotation_xyz


def grid(n: int, size: float, fold_deg: float = 0.0):
    """An n×n square grid (2 triangles a square) of side `size` mm in the xy plane,
    normals +z; folded about x = size/2 into a valley of `fold_deg` when given."""
    xs = np.linspace(0.0, size, n + 1)
    X, Y = np.meshgrid(xs, xs)
    V = np.c_[X.ravel(), Y.ravel(), np.zeros(X.size)]
    if fold_deg:
        V[:, 2] = np.abs(V[:, 0] - size / 2) * np.tan(np.radians(fold_deg) / 2)
    F = []
    for i in range(n):
        for j in range(n):
            a = i * (n + 1) + j
            F += [[a, a + 1, a + n + 2], [a, a + n + 2, a + n + 1]]
    return V, np.array(F)


def two_halves(n=40, size=40.0, noise=0.1, seed=0):
    """Two dips, dip 0 better (σ1 1.2 vs 1.5) on x < size/2, dip 1 on the rest, a
    `noise` share of triangles flipped."""
    V, F = grid(n, size)
    cx = V[F].mean(axis=1)[:, 0]
    S = np.where(cx < size / 2, np.array([[1.2], [1.5]]), np.array([[1.5], [1.2]]))
    flip = np.random.default_rng(seed).random(len(F)) < noise
    S[:, flip] = S[::-1][:, flip]
    return V, F, S, (cx >= size / 2).astype(int)


def test_face_adjacency_of_a_grid():
    V, F = grid(4, 4.0)
    pairs, length, concave = face_adjacency(V, F)
    # interior edges: 3·4 vertical + 3·4 horizontal + 16 diagonals
    assert len(pairs) == 40
    assert np.isclose(length.sum(), 24.0 + 16 * np.sqrt(2.0))
    assert np.allclose(concave, 0.0)


def test_a_valley_edge_is_concave_and_a_ridge_is_not():
    V, F = grid(4, 4.0, fold_deg=90.0)     # z = |x − 2|: a valley along x = 2
    pairs, length, concave = face_adjacency(V, F)
    assert np.isclose(concave.max(), np.radians(90.0))
    V2 = V.copy()
    V2[:, 2] = -np.abs(V2[:, 0] - 2.0)      # a ridge with normals +z
    _, _, ridge = face_adjacency(V2, F)
    assert np.allclose(ridge, 0.0)


def test_two_dips_each_better_on_one_half_give_two_regions_and_a_straight_seam():
    V, F, S, truth = two_halves()
    pairs, length, concave = face_adjacency(V, F)
    area = np.full(len(F), 0.5)
    data, seam = data_costs(S, area), seam_costs(length, concave, 1.0)
    least = np.argmin(data, axis=0)
    before = region_report(least, pairs, length, area, S, 80.0)
    assert before["regions"] > 50 and before["islands"] > 50      # the per-triangle rule: specks
    labels, account = alpha_expansion(data, pairs, seam, init=least)
    after = region_report(labels, pairs, length, area, S, 80.0)
    assert np.array_equal(labels, truth)
    assert after["regions"] == 2 and after["islands"] == 0
    assert np.isclose(after["seam_length_mm"], 40.0)               # the straight line x = 20
    assert account["energy_mm2"] < account["energy_start_mm2"]


def test_two_labels_reach_the_brute_force_optimum():
    # binary expansion moves are exact: with two labels alpha-expansion is the optimum
    V, F = grid(2, 2.0)
    pairs, length, concave = face_adjacency(V, F)
    rng = np.random.default_rng(3)
    for _ in range(5):
        S = 1.0 + rng.random((2, len(F)))
        data, seam = data_costs(S, np.full(len(F), 1.0)), seam_costs(length, concave, rng.random() * 0.8)
        best = min(labelling_energy(np.array(c), data, pairs, seam) for c in itertools.product(range(2), repeat=len(F)))
        labels, _ = alpha_expansion(data, pairs, seam)
        assert np.isclose(labelling_energy(labels, data, pairs, seam), best, rtol=1e-5)


def test_three_labels_within_the_expansion_bound_and_unreached_stay_out():
    V, F = grid(2, 2.0)
    pairs, length, concave = face_adjacency(V, F)
    rng = np.random.default_rng(5)
    S = 1.0 + rng.random((3, len(F)))
    S[1, 0] = np.nan                  # dip 1 does not reach triangle 0
    S[:, 7] = np.nan                  # no dip reaches triangle 7
    data, seam = data_costs(S, np.full(len(F), 1.0)), seam_costs(length, concave, 0.5)
    labels, _ = alpha_expansion(data, pairs, seam)
    assert labels[7] == -1 and labels[0] != 1
    free = [i for i in range(len(F)) if i != 7]
    best = np.inf
    for c in itertools.product(range(3), repeat=len(free)):
        lab = np.full(len(F), -1)
        lab[free] = c
        best = min(best, labelling_energy(lab, data, pairs, seam))
    # Potts: within a factor 2 of the optimum (Boykov, Veksler & Zabih)
    assert labelling_energy(labels, data, pairs, seam) <= 2.0 * best + 1e-9


def test_a_seam_moves_onto_a_concave_crease():
    # dips alike over a band around the valley x = 20: a flat sheet puts the seam anywhere in
    # the band, the folded one on its crease
    V, F = grid(40, 40.0, fold_deg=90.0)
    pairs, length, concave = face_adjacency(V, F)
    cx = V[F].mean(axis=1)[:, 0]
    S = np.where(cx < 16, np.array([[1.2], [1.5]]), np.where(cx > 27, np.array([[1.5], [1.2]]), 1.3))
    area = np.full(len(F), 0.5)
    labels, _ = alpha_expansion(data_costs(S, area), pairs, seam_costs(length, concave, 1.0))
    a, b = labels[pairs[:, 0]], labels[pairs[:, 1]]
    on_seam = a != b
    assert on_seam.any() and np.allclose(concave[on_seam], np.radians(90.0))


def test_an_island_is_merged_into_its_neighbour_and_an_unreachable_one_stays():
    V, F = grid(20, 20.0)
    pairs, length, concave = face_adjacency(V, F)
    area = np.full(len(F), 0.5)
    c = V[F].mean(axis=1)
    labels = np.zeros(len(F), dtype=int)
    island = (np.abs(c[:, 0] - 5) < 2) & (np.abs(c[:, 1] - 5) < 2)        # 16 mm², label 1
    locked = (np.abs(c[:, 0] - 15) < 2) & (np.abs(c[:, 1] - 15) < 2)      # 16 mm², label 2, only dip 2 reaches it
    labels[island], labels[locked] = 1, 2
    S = np.full((3, len(F)), 1.3)
    S[:2, locked] = np.nan
    data, seam = data_costs(S, area), seam_costs(length, concave, 1.0)
    assert regions_of(labels, pairs).max() + 1 == 3
    merged, n = merge_small_regions(labels, data, pairs, seam, area, 50.0)
    assert n == 1
    assert np.all(merged[island] == 0) and np.all(merged[locked] == 2)
    rep = region_report(merged, pairs, length, area, S, 50.0)
    assert rep["regions"] == 2 and rep["islands"] == 1 and np.isclose(rep["island_area_mm2"], 16.0)
    assert rep["islands_next_to_unreached"] == 0 and rep["unreached_area_mm2"] == 0.0
    assert np.isclose(rep["seam_length_mm"], 16.0)
    assert [r["k"] for r in rep["per_region"]] == [1, 3] and np.isclose(rep["per_region"][1]["area_mm2"], 16.0)


def test_vertex_regions_follow_the_larger_incident_area():
    V, F = grid(2, 2.0)
    face_region = np.array([0, 0, 0, 0, 1, 1, 1, 1])
    stretch = np.ones((2, len(V)))
    reached = np.ones((2, len(V)), dtype=bool)
    reached[1, 8] = False                     # dip 1 cannot print the far corner
    r = vertex_regions(face_region, F, np.ones(len(F)), stretch, reached)
    assert r[0] == 0 and r[8] == 0 and r[6] == 1


# ---------------------------------------------------------------- any placement

def test_directions_are_relative_to_the_rotated_model(tmp_path):
    path = tmp_path / "m.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n")
    inp = MultiImmersionInputs(model_path=str(path), directions=[[0.0, 0.0, -1.0], [1.0, 0.0, -1.0]], up="y",
                               rotate_deg=(0.0, 0.0, 90.0))
    d = inp.file_directions(inp.validate())
    to_placed = rotation_xyz((0.0, 0.0, 90.0)) @ np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]])
    # straight down the placed model is down the file's y axis, whatever the turn about z
    assert np.allclose(d[0], [0.0, -1.0, 0.0])
    assert np.allclose(to_placed @ d[1], np.array([1.0, 0.0, -1.0]) / np.sqrt(2.0))
    with pytest.raises(InputError, match="rotate"):
        MultiImmersionInputs(model_path=str(path), directions=[[0, 0, -1]], rotate_deg=(0.0, np.nan, 0.0)).validate()


def test_an_upright_dip_of_a_y_up_model_is_accepted():
    # file frame: the model's top is +y; the dip travels down -y
    with pytest.raises(InputError, match="points up"):
        parse_direction([0.0, -1.0, 0.0])
    assert np.allclose(parse_direction([0.0, -1.0, 0.0], mount_up=[0.0, 1.0, 0.0]), [0.0, -1.0, 0.0])
    with pytest.raises(InputError, match="points up"):
        parse_direction([0.0, 1.0, -0.2], mount_up=[0.0, 1.0, 0.0])
    V = np.random.default_rng(1).random((30, 3)) * [10.0, 30.0, 10.0]
    pose = dip_pose(V, [0.0, -1.0, 0.0], mount_up=[0.0, 1.0, 0.0])
    R = np.asarray(pose["matrix"])[:3, :3]
    assert np.allclose(R @ [0.0, -1.0, 0.0], [0.0, 0.0, -1.0])
    assert (R @ [0.0, 1.0, 0.0])[2] > 0.99           # the top stays up, on the mount
    # upside down in the file: the half turn
    pose = dip_pose(V, [0.0, 0.0, 1.0], mount_up=[0.0, 0.0, -1.0])
    assert np.allclose(np.asarray(pose["matrix"])[:3, :3] @ [0.0, 0.0, 1.0], [0.0, 0.0, -1.0])


def test_the_command_line_takes_rotate_with_directions(tmp_path, monkeypatch):
    from fabsim.app.cli import hydrograph as cli
    from fabsim.app.cli.main import build_parser

    seen = {}
    monkeypatch.setattr(cli, "run_multi_immersion", lambda inp, out, progress=None: seen.setdefault("inp", inp)
                        and {"ok": True})
    monkeypatch.setattr(cli, "finish", lambda report, out, args: 0)
    args = build_parser().parse_args(["hydrograph", "m.obj", "--directions", "0,0,-1;1,0,-1", "--up", "y",
                                      "--rotate", "0,0,30", "--out", str(tmp_path / "o")])
    cli.cmd_hydrograph(args)
    assert tuple(seen["inp"].rotate_deg) == (0.0, 0.0, 30.0)
    args = build_parser().parse_args(["hydrograph", "m.obj", "--directions", "0,0,-1", "--offset", "5,0"])
    with pytest.raises(InputError, match="--offset"):
        cli.cmd_hydrograph(args)


@pytest.mark.parametrize("opt,value", [("--seam-cost", "-1"), ("--min-region-area", "nan")])
def test_a_bad_segmentation_setting_is_one_line_and_writes_nothing(tmp_path, capsys, opt, value):
    from fabsim.app.cli.main import main as cli_main

    path = tmp_path / "m.obj"
    path.write_text("v 0 0 0\nv 10 0 0\nv 0 10 0\nv 0 0 10\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n")
    out = tmp_path / "out"
    rc = cli_main(["hydrograph", str(path), "--directions", "0,0,-1", opt, value, "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and opt in err[0] and not out.exists()


def test_the_direction_search_works_relative_to_the_placed_model(tmp_path):
    import trimesh

    from fabsim.sim.hydrographics.auto_directions import choose_directions
    from fabsim.sim.model_io import up_matrix

    path = tmp_path / "box.stl"
    trimesh.creation.box((30.0, 20.0, 25.0)).export(path)
    frame = rotation_xyz((0.0, 0.0, 30.0)) @ up_matrix("y")
    cand = np.array([[0.0, 0.0, -1.0], [0.6, 0.0, -0.8]])
    choice = choose_directions(str(path), 2, candidates=cand, refine=0, frame=frame)
    assert len(choice.directions) == 2 and (np.asarray(choice.directions)[:, 2] < 0).all()
    for d, ds in zip(choice.directions, choice.dips):
        # each dip turned the file's own frame: the placed direction pulled back
        assert np.allclose(ds.direction, d @ frame)
