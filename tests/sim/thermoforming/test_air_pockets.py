"""Air pockets, the air-pocket forest and vents (thesis §4.4).

- the forest on a flat sheet whose attachment is scripted: a sealed ring makes a
  root, a line across it splits it into two children, closing makes leaves,
  and the swept volume is the analytic prism volume;
- forming (thesis defaults, 4 mm²): a dish with one cavity gets a vent and, with
  it open, no air stays trapped; without vents its air stays and keeps the
  sheet off the cavity; two separate cavities get one vent each; a dish
  hollowed from below gets its vent through a bent channel; a convex
  dome (the thesis' turtle) gets none (tests/sim/thermoforming/test_molds.py);
- the vented mold: watertight, its volume drops by the vents' volume within
  5 %, readable as 3MF; the vents file round-trips through `--vents`, and a bad
  one fails with a line naming the entry.
"""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import trimesh

from tests import molds
from tests.sheet_grids import flat_grid
from fabsim.sim.thermoforming.air_pockets import AirPocketForest, swept_volume
from fabsim.sim.thermoforming.pipeline import thermoform, write_thermoform_outputs
from fabsim.sim.thermoforming.inputs import ThermoformInputs
from fabsim.sim.thermoforming.vents import VentSizes, vented_mold

AREA = 4.0


# --------------------------------------------------------------------------- the forest, scripted

def grid(n=21, size=40.0):
    return flat_grid(n, size)


def test_swept_volume_of_a_translated_patch_is_area_times_height():
    x, f, _ = grid()
    patch = f[:100]
    a = 0.5 * np.linalg.norm(np.cross(x[patch[:, 1]] - x[patch[:, 0]], x[patch[:, 2]] - x[patch[:, 0]]), axis=1)
    b = x.copy()
    b[:, 2] -= 2.5
    assert swept_volume(patch, x, b) == pytest.approx(-2.5 * a.sum(), rel=1e-12)
    # a patch whose rim stays put: the volume is the one under the dent, whatever the patch's shape
    bent = x.copy()
    r = np.hypot(x[:, 0], x[:, 1])
    bent[:, 2] -= np.clip(10.0 - r, 0, None)         # a cone dent of radius 10, depth 10
    assert swept_volume(f, x, bent) == pytest.approx(-np.pi * 10 ** 2 * 10 / 3, rel=0.02)


def test_forest_root_split_and_leaves_from_scripted_attachment():
    x, f, rim = grid()
    n = 21
    ij = np.c_[np.arange(n * n) % n, np.arange(n * n) // n]
    forest = AirPocketForest(f, rim, over_bed=lambda p: np.zeros(len(p), bool))
    att = np.zeros(n * n, bool)
    step_of = np.full(n * n, -1)

    def attach(mask, step):
        new = mask & ~att
        att[new] = True
        step_of[new] = step

    # step 0: a square ring (i, j in 4..16) seals the middle
    ring = ((np.isin(ij[:, 0], [4, 16]) & (ij[:, 1] >= 4) & (ij[:, 1] <= 16))
            | (np.isin(ij[:, 1], [4, 16]) & (ij[:, 0] >= 4) & (ij[:, 0] <= 16)))
    attach(ring, 0)
    forest.update(0, x, att, step_of, 1000.0)
    assert len(forest.nodes) == 1 and forest.nodes[0].parent is None
    # step 1: a wall at i = 8 cuts it in two unequal halves
    attach((ij[:, 0] == 8) & (ij[:, 1] >= 4) & (ij[:, 1] <= 16), 1)
    forest.update(1, x, att, step_of, 1000.0)
    root = forest.nodes[0]
    assert root.end_reason == "split" and len(root.children) == 2
    # steps 2, 3: the left half closes, then the right half, its last vertex at (13, 10)
    xd = x.copy()
    xd[~att & ~rim, 2] -= 1.0           # the sheet moved 1 mm down into the pocket
    attach((ij[:, 0] < 8), 2)
    forest.update(2, xd, att, step_of, 1000.0)
    right_last = (ij[:, 0] == 13) & (ij[:, 1] == 10)
    attach(~right_last, 3)
    forest.update(3, xd, att, step_of, 1000.0)
    attach(right_last, 4)
    forest.update(4, xd, att, step_of, 1000.0)
    left, right = (forest.nodes[c] for c in root.children)
    assert left.end_reason == right.end_reason == "closed"
    assert (left.end_step, right.end_step) == (2, 4)
    assert right.last_vertex == int(np.nonzero(right_last)[0][0])
    # the dent is piecewise linear, 1 mm deep at every free vertex: its volume is
    # (free vertices) x (cell area); left 3 x 11 vertices, right 7 x 11, 2 mm cells
    cell = (40.0 / 20) ** 2
    assert left.volume_mm3 == pytest.approx(33 * cell, rel=1e-9)
    assert right.volume_mm3 == pytest.approx(77 * cell, rel=1e-9)
    # pruning: a threshold above the left half's volume folds it into the root
    forest.prune(left.volume_mm3 + 1e-6)
    assert left.pruned and not right.pruned
    assert [v.id for v in forest.surviving_leaves()] == [right.id]
    forest.prune(1e9)                   # everything under the threshold: the tree is deleted
    assert forest.surviving_leaves() == [] and root.pruned


def test_open_to_the_bed_is_not_a_pocket():
    x, f, rim = grid()
    n = 21
    ij = np.c_[np.arange(n * n) % n, np.arange(n * n) // n]
    ring = ((np.isin(ij[:, 0], [4, 16]) & (ij[:, 1] >= 4) & (ij[:, 1] <= 16))
            | (np.isin(ij[:, 1], [4, 16]) & (ij[:, 0] >= 4) & (ij[:, 0] <= 16)))
    # everything over x > 5 mm is "over the bed" (perforated): the sealed square reaches it
    forest = AirPocketForest(f, rim, over_bed=lambda p: p[:, 0] > 5.0)
    forest.update(0, x, ring, np.where(ring, 0, -1), 1000.0)
    assert forest.nodes == []


def test_depressions_of_the_top_surface():
    """Standing water on the mold seen from above: the dish's spherical cap holds
    pi h^2 (3R - h) / 3; a dome and a cone hold none."""
    from fabsim.sim.thermoforming.air_pockets import mold_depressions

    a, h = 12.0, 8.0
    R = (a * a + h * h) / (2 * h)
    cap = np.pi * h * h * (3 * R - h) / 3
    for solid, count, vol in ((molds.dish_solid(cavity_radius=a, cavity_depth=h), 1, cap),
                              (molds.hemisphere_solid(), 0, 0.0), (molds.truncated_cone_solid(), 0, 0.0)):
        tm = molds.to_trimesh(solid)
        d = mold_depressions(tm.vertices, tm.faces, 110.0, cell_mm=0.25)
        assert d["count"] == count
        if count:
            assert d["volumes_mm3"][0] == pytest.approx(vol, rel=0.01)
            assert d["max_depth_mm"] == pytest.approx(h, abs=0.05)


# --------------------------------------------------------------------------- forming

@pytest.fixture(scope="module", autouse=True)
def one_thread():
    """Pockets come from element-scale wrinkles, which amplify round-off: one native
    thread makes these runs bitwise repeatable (OpenMP teams vary with the load)."""
    from fabsim import _core

    before = _core.get_num_threads()
    _core.set_num_threads(1)
    yield
    _core.set_num_threads(before)


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    return tmp_path_factory.mktemp("air")


def _form(path, **kw):
    return thermoform(ThermoformInputs(mold_path=str(path), max_area_mm2=AREA, linear_solver="ldlt",
                                       preview=False, **kw))


@pytest.fixture(scope="module")
def dish(workdir):
    path = molds.dish(workdir / "dish.stl")
    res = _form(path)
    out = workdir / "dish_out"
    write_thermoform_outputs(res, out)
    return path, res, out


def test_a_cavity_gets_a_vent_and_with_it_no_air_stays(dish):
    _, res, _ = dish
    d = res.report.data
    first = d["air_pockets"]["first_pass"]
    assert d["air_pockets"]["mode"] == "detect_then_vent" and d["air_pockets"]["depressions"]["count"] == 1
    assert len(first["surviving_leaves"]) == 1 and d["vents"]["count"] == 1
    leaf = first["nodes"][first["surviving_leaves"][0]]
    assert leaf["volume_with_pruned_mm3"] > 100.0          # the cavity: ~1.8 cm³ under the draped sheet
    vent = np.array(d["vents"]["vents"][0]["position_mm"])
    # at the cavity's bottom: the centre, 8 mm below the top (20 mm)
    assert np.hypot(vent[0], vent[1]) < 4.0 and vent[2] == pytest.approx(12.0, abs=0.3)
    second = d["air_pockets"]["second_pass"]
    assert second["trapped_pockets_above_threshold"] == 0
    assert second["trapped_volume_at_end_mm3"] < d["air_pockets"]["threshold_mm3"]
    assert d["error"]["mold_coverage_above_2mm"] > 0.95
    assert "second_vacuum_pass" in d["operators"]["used"]


def test_without_vents_the_air_keeps_the_sheet_off(dish, workdir):
    path, vented, _ = dish
    res = _form(path, no_vents=True)
    d = res.report.data
    trapped = d["air_pockets"]["first_pass"]["trapped_volume_at_end_mm3"]
    assert trapped > 100.0
    assert any("trap" in w for w in d["warnings"])
    assert d["error"]["mold_coverage_above_2mm"] < vented.report.data["error"]["mold_coverage_above_2mm"] - 0.03
    assert d["air_pockets"]["vents_that_would_help"], "the report should say where a vent would help"


def test_two_separate_cavities_get_one_vent_each(workdir):
    path = molds.dish(workdir / "dish2.stl", radius=24.0, cavities=((-15.0, 0.0), (15.0, 0.0)),
                      cavity_radius=10.0, cavity_depth=6.0)
    d = _form(path).report.data
    vents = np.array([v["position_mm"] for v in d["vents"]["vents"]])
    assert len(vents) == 2
    assert sorted(np.sign(vents[:, 0])) == [-1.0, 1.0]
    assert np.all(np.abs(np.abs(vents[:, 0]) - 15.0) < 4.0)
    assert d["air_pockets"]["second_pass"]["trapped_pockets_above_threshold"] == 0


def test_a_deep_vertical_walled_bowl_is_vented_until_no_air_stays(workdir):
    """A block with a cylindrical cavity (r 15, 10 mm deep, vertical walls): the
    sheet seals the rim, then the floor and wall meet in a ring that splits into
    several pockets. Vents at the leaves, plus any vented pass's leftovers, leave
    less than the threshold of air."""
    path = molds.deep_bowl(workdir / "bowl.stl", outer=80.0, height=25.0, r_cavity=15.0, depth=10.0)
    d = _form(path).report.data
    ap = d["air_pockets"]
    assert ap["depressions"]["count"] == 1
    assert ap["depressions"]["volumes_mm3"][0] == pytest.approx(np.pi * 15.0 ** 2 * 10.0, rel=0.02)
    assert d["vents"]["count"] >= 1
    inside = [v for v in d["vents"]["vents"] if np.hypot(*v["position_mm"][:2]) < 15.5]
    assert inside, "a vent must be in the cavity"
    assert ap["second_pass"]["trapped_volume_at_end_mm3"] < ap["threshold_mm3"]
    assert all(v["drillable"] for v in d["vents"]["vents"])


def test_a_hollowed_mold_is_vented_through_a_bent_channel(workdir):
    """The dish hollowed from below (tests/molds.hollow_dish_solid): straight down
    from the cavity's floor the channel would break into the hollow, and no point
    of the cavity has a vertical channel clear to the base (the thesis' rule left
    this vent to the user, and the pocket's air under the sheet). The channel
    bends instead, out to the hollow's wall and down inside it; with it open
    no air stays, and the drilled mold is one closed solid with one tunnel."""
    path = molds.hollow_dish(workdir / "hollow.stl", hollow_radius=20.0, hollow_height=6.0)
    res = _form(path)
    d = res.report.data
    assert len(d["air_pockets"]["first_pass"]["surviving_leaves"]) == 1 and d["vents"]["count"] == 1
    vent = d["vents"]["vents"][0]
    p, chan = np.array(vent["position_mm"]), np.array(vent["channel_mm"])
    assert vent["drillable"] and vent["moved_mm"] == 0.0
    assert np.hypot(p[0], p[1]) < 4.0 and p[2] == pytest.approx(12.0, abs=0.3)   # the cavity's floor
    r2 = 0.5 * d["vents"]["sizes"]["channel_diameter_mm"]
    assert chan.shape == (3, 3) and chan[1][2] > 6.0 + r2 and chan[2][2] == pytest.approx(0.0)
    assert 20.0 + 0.9 * r2 <= np.hypot(*chan[2][:2]) <= 30.0 - 0.9 * r2   # down inside the hollow's wall
    second = d["air_pockets"]["second_pass"]
    assert second["trapped_volume_at_end_mm3"] < d["air_pockets"]["threshold_mm3"]
    assert second["pockets_left"] == []
    v, f, _ = vented_mold(res.mold, res.vents, VentSizes(**d["vents"]["sizes"]))
    m = trimesh.Trimesh(v, f, process=True)
    assert m.is_watertight and m.is_volume and m.euler_number == 0


def test_vented_mold_is_watertight_and_loses_the_vents_volume(dish):
    path, res, out = dish
    files = json.loads((out / "report.json").read_text())["files"]
    assert {"vents.json", "mold_vented.stl", "mold_vented.3mf"} <= set(files)
    orig = trimesh.load(path, force="mesh")
    for name in ("mold_vented.stl", "mold_vented.3mf"):
        m = trimesh.load(out / name, force="mesh")
        assert m.is_watertight and m.is_volume
        assert m.euler_number == 2 - 2 * 1                 # one vent: one tunnel through the solid
        sizes = res.report.data["vents"]["sizes"]
        v = np.array(res.report.data["vents"]["vents"][0]["position_mm"])
        r1, r2 = 0.5 * sizes["surface_diameter_mm"], 0.5 * sizes["channel_diameter_mm"]
        d1 = sizes["surface_depth_mm"]
        nominal = np.pi * r1 ** 2 * d1 + np.pi * r2 ** 2 * (v[2] - d1)   # vertical vent at the bottom
        assert orig.volume - m.volume == pytest.approx(nominal, rel=0.05)


def test_vents_file_round_trip_and_bad_files(dish, tmp_path):
    path, res, out = dish
    again = _form(path, vents_path=str(out / "vents.json"))
    d = again.report.data
    assert d["air_pockets"]["mode"] == "vents_file" and d["vents"]["count"] == 1
    assert d["air_pockets"]["first_pass"]["trapped_pockets_above_threshold"] == 0
    bad = tmp_path / "bad.json"
    cases = {
        '{"vents": [{"position_mm": [0, 0, 12]},\n {"position_mm": [0, 0, 40]}]}': "entry 1 (line 2)",
        '{"vents": [ {"position_mm": [0, 0, 12] ]}': "malformed JSON at line 1",
        '{"vents": [{"position_mm": [0, 0]}]}': "entry 0 (line 1): position_mm must be three",
        '[1, 2]': 'a list "vents"',
    }
    for text, expect in cases.items():
        bad.write_text(text)
        target = tmp_path / "never"
        r = subprocess.run([sys.executable, "-m", "fabsim", "thermoform", str(path), "--vents", str(bad),
                            "--max-area", "8", "--out", str(target), "--no-preview"],
                           capture_output=True, text=True)
        assert r.returncode != 0
        lines = [ln for ln in r.stderr.splitlines() if ln.startswith("fabsim: error")]
        assert len(lines) == 1 and str(bad) in lines[0] and expect in lines[0], r.stderr
        assert not target.exists()
