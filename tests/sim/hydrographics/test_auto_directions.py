"""Automatic dipping directions (issue 5 item 3, sim/hydrographics/auto_directions.py).

The search's objective on synthetic (candidates x faces) stretch matrices whose
optimum is known by construction, the vectorised scoring against a literal
per-subset evaluation of the documented objective, the dip order, the
unreachable-surface mask, the candidate set and the bad-input errors.
"""
from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from fabsim.sim.hydrographics import auto_directions as ad
from fabsim.sim.errors import InputError

NAN = np.nan


def _groups(rows, sizes=(1, 1, 1, 1), per=5):
    """Stretch matrix: each row gives one value per face group (NaN: not covered),
    each group `per` faces of area sizes[g]."""
    S = np.repeat(np.asarray(rows, dtype=float), per, axis=1)
    area = np.repeat(np.asarray(sizes, dtype=float), per) / per
    return S, area


# four equal groups A B C D
TRAP = [[2.0, 2.0, 2.0, 2.0],      # c0: covers everything, evenly 2.0: the best single dip
        [1.1, 1.1, NAN, NAN],      # c1: A, B only
        [NAN, NAN, 1.1, 1.1],      # c2: C, D only
        [1.0, 1.5, 1.5, 3.0]]      # c3: covers all, one bad group


def test_exact_search_finds_the_pair_greedy_misses():
    S, area = _groups(TRAP)
    one = ad.rank_subsets(S, area, 1)
    assert one.best.tolist() == [0]            # the only single dip with worst 2.0 at full coverage
    two = ad.rank_subsets(S, area, 2)
    # greedy from the best single dip would keep c0 ({c0,c1}: worst 2.0); the optimum is {c1,c2}: 1.1
    assert sorted(two.best.tolist()) == [1, 2]
    r = two.row(0)
    assert r["worst_stretch"] == pytest.approx(1.1) and r["coverage"] == pytest.approx(1.0)
    assert two.exact and len(two.order) == math.comb(4, 2)
    # the next best set: {c1, c3}: A 1.0, B 1.1, C 1.5, D 3.0 -> worst 3.0 loses to {c0, c1} etc.
    assert two.row(1)["worst_stretch"] > 1.1


def test_swap_search_reaches_the_same_optimum():
    S, area = _groups(TRAP)
    loc = ad.rank_subsets(S, area, 2, exact_limit=0)
    assert not loc.exact and sorted(loc.best.tolist()) == [1, 2]


def test_coverage_is_a_constraint_not_something_to_trade():
    S, area = _groups([[2.0, 2.0, 2.0, 2.0],
                       [1.0, 1.0, 1.0, NAN]])   # lower stretch, but leaves D bare
    assert ad.rank_subsets(S, area, 1).best.tolist() == [0]
    # with a slack larger than D's quarter of the area the bare set is allowed and wins on stretch
    assert ad.rank_subsets(S, area, 1, coverage_slack=0.3).best.tolist() == [1]
    # a coverage target below what can be reached: 0.75 is enough
    assert ad.rank_subsets(S, area, 1, coverage_target=0.75, coverage_slack=0.0).best.tolist() == [1]


def test_ties_in_worst_stretch_go_to_coverage_then_mean():
    S, area = _groups([[3.0, 1.0, 1.0, NAN],     # worst 3, coverage .75
                       [3.0, 2.0, 2.0, 2.0],     # worst 3, full coverage, mean 2.25
                       [3.0, 1.2, 1.2, 1.2]])    # worst 3, full coverage, mean 1.65
    rk = ad.rank_subsets(S, area, 1, coverage_slack=0.5)
    assert [rk.scores.subsets[k][0] for k in rk.order] == [2, 1, 0]


def _literal(S, area, n, target, slack):
    """The documented objective, one subset at a time, in plain Python."""
    C, F = S.shape
    reach = [any(np.isfinite(S[c, f]) for c in range(C)) for f in range(F)]
    a_r = sum(area[f] for f in range(F) if reach[f])
    rows = []
    for sub in itertools.combinations(range(C), n):
        best = [min((S[c, f] for c in sub if np.isfinite(S[c, f])), default=math.inf) for f in range(F)]
        cov = sum(area[f] for f in range(F) if reach[f] and best[f] < math.inf) / a_r
        fin = [f for f in range(F) if best[f] < math.inf and area[f] > 0]
        worst = max((best[f] for f in fin), default=math.inf)
        mean = sum(best[f] * area[f] for f in fin) / sum(area[f] for f in fin) if fin else math.inf
        rows.append((sub, cov, worst, mean))
    c_req = min(target, max(r[1] for r in rows)) - slack
    feas = [r for r in rows if r[1] >= c_req - 1e-12]
    return min(feas, key=lambda r: (r[2], -r[1], r[3]))


@pytest.mark.parametrize("seed", range(6))
def test_vectorised_scores_match_the_literal_objective(seed):
    rng = np.random.default_rng(seed)
    C, F, n = 7, 40, 1 + seed % 3
    S = 1.0 + rng.gamma(2.0, 0.5, size=(C, F))
    S[rng.random((C, F)) < 0.35] = np.nan      # each dip misses about a third
    S[:, :2] = np.nan                          # two faces nobody reaches
    area = rng.uniform(0.5, 2.0, F)
    area[5] = 0.0                              # a capped face: not part of the surface
    rk = ad.rank_subsets(S, area, n, coverage_slack=0.02)
    sub, cov, worst, mean = _literal(S, area, n, 1.0, 0.02)
    r = rk.row(0)
    assert tuple(r["subset"]) == sub
    assert r["coverage"] == pytest.approx(cov) and r["worst_stretch"] == pytest.approx(worst)
    assert r["mean_stretch"] == pytest.approx(mean)


def test_select_reports_single_hand_and_unreachable():
    S, area = _groups(TRAP + [[NAN, NAN, NAN, NAN]], sizes=(1, 1, 1, 1))
    S = np.c_[S, np.full((5, 3), np.nan)]        # three faces no candidate reaches
    area = np.r_[area, [0.5, 0.25, 0.25]]
    out = ad.select(S, np.isfinite(S), area, 2, hand_rows=[0, 3])
    assert sorted(out["subset"]) == [1, 2]
    assert out["single"]["subset"] == [0] and out["single"]["worst_stretch"] == pytest.approx(2.0)
    assert out["hand"]["subset"] == [0, 3]
    assert out["hand"]["worst_stretch"] == pytest.approx(2.0)   # {c0,c3}: A 1.0 B 1.5 C 1.5 D 2.0
    assert out["stats"]["worst_stretch"] <= out["hand"]["worst_stretch"]
    assert out["stats"]["coverage"] >= out["hand"]["coverage"] - 1e-12
    assert out["unreachable"].sum() == 3 and out["unreachable"][-3:].all()
    assert out["unreachable_area_fraction"] == pytest.approx(1.0 / 5.0)
    assert out["stats"]["coverage"] == pytest.approx(1.0)      # of the reachable surface
    assert not out["uncovered"].any()


def test_dip_order_minimises_rewetting():
    # 3 dips, 3 regions of areas 5, 3, 2. Dip 2's film spreads over regions 0
    # and 1 (it must go first); dip 0's film also lands on region 1 (0 before 1);
    # dip 1's film stays in its own region.
    F = 10
    region = np.array([0] * 5 + [1] * 3 + [2] * 2)
    area = np.ones(F)
    covered = np.zeros((3, F), dtype=bool)
    covered[0, :7] = True          # region 0 + two faces of region 1
    covered[1, 5:8] = True         # region 1 only
    covered[2, :] = True           # everything
    order, info = ad.dip_order(covered, region, area)
    assert order == [2, 0, 1]
    assert info["rewet_area_mm2"] == 0.0 and info["rewet_area_worst_order_mm2"] > 0


def test_dip_order_ties_put_the_larger_region_first():
    region = np.array([0, 1, 1, 1, 2, 2])
    covered = np.eye(3, dtype=bool)[region].T    # each film only on its own region: no rewetting at all
    order, info = ad.dip_order(covered, region, np.ones(6))
    assert order == [1, 2, 0] and info["rewet_area_mm2"] == 0.0


def test_candidate_set_is_allowed_spread_and_holds_the_hand_choice():
    cand, labels = ad.candidate_directions(24)
    assert np.allclose(np.linalg.norm(cand, axis=1), 1.0)
    assert ad.allowed_directions(cand).all()
    assert 20 <= len(cand) <= 30
    for name, v in ad.hand_directions().items():
        assert labels[int(np.argmax(cand @ v))] == name and np.max(cand @ v) == pytest.approx(1.0)
    cosang = cand @ cand.T - 2 * np.eye(len(cand))
    assert np.degrees(np.arccos(cosang.max())) >= ad.DUPLICATE_DEG
    # evenly spread: every direction of the hemisphere is within 30° of a candidate
    probe = ad.fibonacci_directions(2000)
    nearest = np.degrees(np.arccos(np.clip((probe @ cand.T).max(axis=1), -1, 1)))
    assert nearest.max() < 30.0
    assert "+z" not in labels and not ad.allowed_directions(np.array([0.0, 0.1, 1.0]))[0]


@pytest.mark.parametrize("bad, msg", [(0, "at least one dip"), (-2, "at least one dip"), (2.5, "whole number"),
                                      ("two", "whole number"), ("nan", "whole number"), (30, "more dips than")])
def test_bad_n_is_one_clear_line(bad, msg):
    with pytest.raises(InputError) as e:
        ad.check_n(bad, 29)
    assert msg in str(e.value) and "\n" not in str(e.value)


def test_check_n_accepts_whole_numbers():
    assert ad.check_n(3, 29) == 3 and ad.check_n("2", 29) == 2 and ad.check_n(2.0, 29) == 2


def test_rank_subsets_rejects_more_dips_than_candidates():
    S, area = _groups(TRAP)
    with pytest.raises(InputError, match="out of 4 candidates"):
        ad.rank_subsets(S, area, 5)


def test_area_quantile():
    v = np.array([1.0, 2.0, 3.0, np.nan])
    a = np.array([1.0, 1.0, 2.0, 5.0])
    assert ad.area_quantile(v, a, 0.5) == 2.0
    assert ad.area_quantile(v, a, 0.99) == 3.0
    assert ad.area_quantile(v, a, 0.2) == 1.0


def test_cow_auto_directions_beat_the_hand_choice(tmp_path):
    """On the bundled cow (upright, ~100 mm): the chosen 2 and 3 dips are at
    least as good as the axis-aligned hand choice evaluated on the same runs
    (worst σ1 no higher, coverage no lower than the declared slack), cover
    > 95 % of the reachable surface and beat the best single dip's worst σ1."""
    from fabsim.sim.bench.multi_immersion import SCALE, upright_cow

    cow = str(upright_cow(tmp_path / "cow.obj"))
    ch = ad.choose_directions(cow, 3, candidates=8, scale=SCALE, threads=2, refine=0)
    rep = ch.report
    assert len(ch.directions) == 3 and ad.allowed_directions(ch.directions).all()
    assert rep["runs"] == len(ch.candidates) and len(rep["candidates"]) == len(ch.candidates)
    hand_rows = [i for i, c in enumerate(rep["candidates"]) if c["source"] == "axis"]
    for n in (2, 3):
        out = ad.select(ch.stretch, ch.covered, ch.face_area, n, hand_rows=hand_rows)
        st, hand, single = out["stats"], out["hand"], out["single"]
        assert st["worst_stretch"] <= hand["worst_stretch"] + 1e-9, (n, st, hand)
        assert st["coverage"] >= hand["coverage"] - 1e-12, (n, st, hand)   # at least as good on both counts
        assert st["coverage"] > 0.95
        assert st["worst_stretch"] < single["worst_stretch"]
    # the AutoChoice is the n = 3 selection, in dip order, with a consistent segmentation
    best = ad._as_inf(ch.stretch, ch.covered)[ch.candidate_indices].min(axis=0)
    assert rep["chosen"]["worst_stretch"] == pytest.approx(best[ch.region >= 0].max())
    for k in range(3):
        sel = ch.region == k
        assert np.all(ch.covered[ch.candidate_indices[k]][sel])
    assert (ch.unreachable == (~ch.reachable & (ch.face_area > 0))).all()
    assert [d["dip"] for d in rep["chosen"]["dips"]] == [1, 2, 3]
    assert rep["timings_s"]["total"] > 0 and rep["why"]
    # what the multi-immersion pipeline gets: JSON-ready, the mask as face indices, directions in dip order
    import json

    from fabsim.sim.report import plain

    info = ad.directions_info(ch)
    json.dumps(plain(info), allow_nan=False)
    assert info["auto_directions"]["unreachable"]["face_indices"] == np.flatnonzero(ch.unreachable).tolist()
    assert np.allclose(info["directions_in_dip_order"], ch.directions)


def test_unreachable_map_colours():
    faces = np.array([[0, 1, 2], [1, 3, 2], [3, 4, 2]])
    col = ad.unreachable_vertex_colours(faces, 6, np.array([True, False, False]), np.array([False, False, True]))
    assert np.allclose(col[[0, 1, 2]], ad.UNREACHABLE_COLOUR)     # every corner of the unreachable face
    assert np.allclose(col[[3, 4]], ad.UNCOVERED_COLOUR)
    assert np.allclose(col[5], ad.REACHED_COLOUR)                 # on no listed face


def test_worker_processes_give_the_same_matrix(tmp_path):
    """The process-pool path (workers=2) evaluates the same runs as the serial one."""
    import trimesh

    m = trimesh.creation.box((40.0, 30.0, 20.0))
    v, f = trimesh.remesh.subdivide_to_size(m.vertices, m.faces, max_edge=5.0)
    box = str(tmp_path / "box.obj")
    trimesh.Trimesh(v, f, process=False).export(box)
    kw = dict(candidates=3, refine=0, dpi=10, track_spacing_mm=2.0, depth_step_mm=2.0, contour_edge_mm=2.0)
    a = ad.choose_directions(box, 2, workers=1, threads=1, **kw)
    b = ad.choose_directions(box, 2, workers=2, threads=2, **kw)
    assert np.array_equal(a.covered, b.covered)
    assert np.allclose(a.stretch, b.stretch, equal_nan=True)
    assert a.candidate_indices == b.candidate_indices and b.report["workers"] == 2


# --------------------------------------------------------------------------- the command line

@pytest.fixture(scope="module")
def small_box(tmp_path_factory):
    import trimesh

    p = tmp_path_factory.mktemp("auto") / "box.obj"
    m = trimesh.creation.box((40.0, 30.0, 20.0))
    v, f = trimesh.remesh.subdivide_to_size(m.vertices, m.faces, max_edge=5.0)
    trimesh.Trimesh(v, f, process=False).export(p)
    return p


@pytest.mark.parametrize("extra, words", [
    (["--auto-directions", "0"], "at least one dip"),
    (["--auto-directions", "1.5"], "whole number of dips"),
    (["--auto-directions", "three"], "whole number of dips"),
    (["--auto-directions", "9", "--auto-candidates", "2"], "more dips than the 7 candidate directions"),
    (["--auto-directions", "2", "--directions", "0,0,-1"], "not both"),
    (["--auto-directions", "2", "--pose", "10,0,0,0,0,0"], "drop --pose"),
])
def test_cli_bad_auto_directions_is_one_line(small_box, tmp_path, capsys, extra, words):
    from fabsim.app.cli.main import main as cli_main

    out = tmp_path / "out"
    rc = cli_main(["hydrograph", str(small_box), "--out", str(out), *extra])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and words in err[0], err
    assert not out.exists()


def test_cli_auto_directions_feeds_the_pipeline(small_box, tmp_path):
    """--auto-directions 2: the search's directions, in its dip order, are the
    pipeline's dips; its account is in report.json; unreachable.png is written."""
    import json

    from fabsim.app.cli.main import main as cli_main

    out = tmp_path / "out"
    rc = cli_main(["hydrograph", str(small_box), "--auto-directions", "2", "--auto-candidates", "3",
                   "--film-model", "stokes", "--dpi", "20", "--quiet", "--out", str(out)])
    assert rc == 0
    rep = json.loads((out / "report.json").read_text())
    choice = rep["directions_choice"]
    auto = choice["auto_directions"]
    assert choice["source"] == "auto" and auto["n"] == 2 and "least" in auto["why"]
    assert len(auto["candidates"]) == 3 + len(ad.hand_directions())
    dips = [d["direction"] for d in auto["chosen"]["dips"]]
    assert np.allclose([d["direction_model"] for d in rep["directions"]], dips)
    assert np.allclose(choice["directions_in_dip_order"], dips)
    assert auto["hand_choice"]["worst_stretch"] >= auto["chosen"]["worst_stretch"] - 1e-9
    assert (out / "unreachable.png").is_file() and "unreachable.png" in rep["files"]
    for k in (1, 2):
        assert (out / f"pose_{k}.json").is_file()


def _tall_box(path):
    import trimesh

    m = trimesh.creation.box((20.0, 20.0, 80.0))
    v, f = trimesh.remesh.subdivide_to_size(m.vertices, m.faces, max_edge=5.0)
    trimesh.Trimesh(v, f, process=False).export(path)
    return str(path)


def test_directions_that_do_not_fit_the_film_are_left_out_and_said_so(tmp_path):
    """A 20x20x80 mm post on a 60x60 mm film: dipped near -z it fits, tipped
    over it does not; those candidates are reported as skipped, the rest searched."""
    box = _tall_box(tmp_path / "post.obj")
    kw = dict(candidates=6, refine=0, film_size_mm=(60.0, 60.0))
    ch = ad.choose_directions(box, 2, **kw)
    sk = ch.report["skipped"]
    assert sk and all("larger than the film" in s["reason"] for s in sk)
    assert {"+x", "-x", "+y", "-y"} <= {s["label"] for s in sk}
    assert len(ch.candidates) + len(sk) == 6 + len(ad.hand_directions())
    assert ch.report["hand_choice"]["labels"] == ["-z"]            # the only hand direction that fits
    assert np.all(ch.directions[:, 2] < -0.5)                       # only steep dips fit
    with pytest.raises(InputError, match="only .* candidate directions can be dipped"):
        ad.choose_directions(box, len(ch.candidates) + 1, **kw)


def test_cancel_stops_the_search(tmp_path):
    from fabsim.sim.errors import Cancelled

    box = _tall_box(tmp_path / "post.obj")
    with pytest.raises(Cancelled):
        ad.choose_directions(box, 1, candidates=2, cancel=lambda: True)


def test_a_pocket_opening_to_the_mount_is_reported_unreachable(tmp_path):
    """A 40x40x30 mm block with a 16x16x10 mm pocket in its top (+z, the
    mount's side: every allowed dip puts it in last, and the film closes over
    it): the unreachable surface is the pocket's floor and the lower walls,
    nothing outside the pocket, and it is drawn as a map."""
    import manifold3d as m3d
    import trimesh

    from fabsim.sim.hydrographics.dip_stretch import load_reference

    cup = m3d.Manifold.cube([40, 40, 30], True) - m3d.Manifold.cube([16, 16, 20], True).translate([0, 0, 15])
    mesh = cup.to_mesh()
    v, f = trimesh.remesh.subdivide_to_size(np.asarray(mesh.vert_properties)[:, :3], np.asarray(mesh.tri_verts),
                                            max_edge=3.0)
    path = str(tmp_path / "cup.obj")
    trimesh.Trimesh(v, f).export(path)
    ch = ad.choose_directions(path, 3, candidates=12)
    ref = load_reference(path)
    c = ref.vertices[ref.faces].mean(axis=1)
    pocket = (np.abs(c[:, 0]) < 8.01) & (np.abs(c[:, 1]) < 8.01) & (c[:, 2] > 4.9)
    floor = pocket & (np.abs(c[:, 2] - 5.0) < 0.01)
    assert ch.unreachable.any() and not (ch.unreachable & ~pocket).any()
    area = ch.face_area
    assert area[ch.unreachable & floor].sum() >= 0.9 * area[floor].sum()
    un = ch.report["unreachable"]
    assert un["area_fraction"] == pytest.approx(area[ch.unreachable].sum() / area.sum())
    assert un["area_fraction"] > area[floor].sum() / area.sum() - 1e-9
    info = ad.directions_info(ch)["auto_directions"]
    ad.write_unreachable_map(tmp_path / "unreachable.png", ref.vertices, ref.faces, info)
    from PIL import Image

    with Image.open(tmp_path / "unreachable.png") as im:
        px = np.asarray(im.convert("RGB")).astype(int)[60:]   # below the title and legend (its red swatch)
    red = (px[..., 0] > 120) & (px[..., 1] < 80) & (px[..., 2] < 80)
    assert red.sum() > 50                                  # the pocket shows in the views


def test_never_less_coverage_than_the_hand_choice():
    """Inside the coverage slack a lower-stretch set would leave a sliver bare that the
    hand choice covers; the hand choice's coverage is a floor, so the search keeps it."""
    F = 1000
    area = np.ones(F)
    S = np.full((2, F), 5.0)              # c0 (hand): covers everything, worst 5
    S[1] = 1.1                            # c1: far less stretch ...
    S[1, 0] = np.nan                      # ... but misses one face in a thousand (inside the slack)
    free = ad.select(S, np.isfinite(S), area, 1)
    assert free["subset"] == [1]          # without a hand choice the slack lets c1 win
    out = ad.select(S, np.isfinite(S), area, 1, hand_rows=[0])
    assert out["subset"] == [0]
    assert out["stats"]["coverage"] >= out["hand"]["coverage"]
    assert out["stats"]["worst_stretch"] <= out["hand"]["worst_stretch"]
