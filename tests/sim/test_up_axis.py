"""--up (sim/model_io.py): the model file's axis that becomes the machine's +z,
turned before the finer rotation; glTF/GLB are Y-up by their specification.

- the bundled Spot (Y-up) with up y is placed exactly as with --rotate 90,0,0;
- each of the six axes: the placed heights are the file's coordinate along it;
- a Y-up GLB (a box tall along y) stands up without being asked, an OBJ of it does not;
- the order: --up first, then --rotate's tilt;
- --up auto (thermoforming): a mushroom lying on its side is stood on its cap
  (no undercut), and the six areas are reported;
- hydrographics: the pose applies after --up; a measured pose matrix takes no --up;
- multi-immersion directions are in the frame after --up.
"""
from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh
from manifold3d import Manifold

from tests import molds
from fabsim.resources import model_path
from fabsim.sim.errors import InputError
from fabsim.sim.hydrographics.inputs import HydrographInputs, MultiImmersionInputs
from fabsim.sim.hydrographics.placement import pose_model
from fabsim.sim.model_io import default_up, load_mold, rotation_xyz, up_matrix, UP_AXES
from fabsim.sim.thermoforming.undercut import choose_up, undercut_map

SPOT = model_path("spot", "spot_triangulated.obj")


def _hull(tmp_path, name="hull.ply"):
    """A closed, irregular convex solid (every axis has a different extent and shape) as PLY,
    and its vertices as the file holds them."""
    rng = np.random.default_rng(7)
    pts = rng.normal(size=(60, 3)) * [9.0, 14.0, 6.0] + [3.0, -2.0, 5.0]
    path = tmp_path / name
    trimesh.convex.convex_hull(pts).export(path)
    return path, np.asarray(trimesh.load(str(path), process=False).vertices, dtype=np.float64)


def test_spot_up_y_is_rotate_90_0_0():
    a = load_mold(SPOT, scale=50.0, up="y")
    b = load_mold(SPOT, scale=50.0, rotate_deg=(90.0, 0.0, 0.0))
    assert a.up == "y" and b.up == "z"
    assert np.array_equal(a.faces, b.faces)
    assert np.abs(a.vertices - b.vertices).max() < 1e-9 * np.ptp(a.vertices, axis=0).max()
    # Spot's file has its height along y: stood up, that is the placed z extent
    raw = np.asarray(trimesh.load(str(SPOT), force="mesh", process=False).vertices) * 50.0
    assert np.ptp(a.vertices[:, 2]) == pytest.approx(np.ptp(raw[:, 1]), rel=1e-12)


@pytest.mark.parametrize("axis", list(UP_AXES))
def test_each_axis_becomes_plus_z(tmp_path, axis):
    path, v = _hull(tmp_path)
    d = np.asarray(UP_AXES[axis])
    m = load_mold(path, up=axis)
    assert m.up == axis
    # the placed heights are the file's coordinate along the axis, from its lowest point
    h = v @ d
    assert np.allclose(np.sort(m.vertices[:, 2]), np.sort(h - h.min()), atol=1e-9)
    r = up_matrix(axis)
    assert np.allclose(r @ d, [0.0, 0.0, 1.0]) and np.linalg.det(r) == pytest.approx(1.0)
    # a turn, not a mirror: the placed solid is the file's turned by r, recentred
    placed = v @ r.T
    placed -= [0.5 * (placed[:, 0].min() + placed[:, 0].max()), 0.5 * (placed[:, 1].min() + placed[:, 1].max()),
               placed[:, 2].min()]
    order = np.lexsort(placed.T)
    assert np.allclose(np.asarray(m.vertices)[np.lexsort(m.vertices.T)], placed[order], atol=1e-9)


def test_up_applies_before_the_rotation(tmp_path):
    path, v = _hull(tmp_path)
    m = load_mold(path, up="x", rotate_deg=(0.0, 0.0, 30.0))
    turned = v @ (rotation_xyz((0.0, 0.0, 30.0)) @ up_matrix("x")).T
    assert np.allclose(np.sort(m.vertices[:, 2]), np.sort(turned[:, 2] - turned[:, 2].min()), atol=1e-9)
    # the other order (tilt first) gives other heights: the test can tell them apart
    other = v @ (up_matrix("x") @ rotation_xyz((0.0, 0.0, 30.0))).T
    assert not np.allclose(np.sort(m.vertices[:, 2]), np.sort(other[:, 2] - other[:, 2].min()), atol=1e-3)


def test_a_y_up_glb_stands_up_on_its_own(tmp_path):
    box = trimesh.creation.box(extents=(10.0, 40.0, 20.0))   # tall along y, as glTF means up
    glb, obj = tmp_path / "tall.glb", tmp_path / "tall.obj"
    box.export(glb)
    box.export(obj)
    assert default_up(glb) == "y" and default_up(obj) == "z"
    g = load_mold(glb)
    assert g.up == "y"
    assert np.ptp(g.vertices, axis=0) == pytest.approx([10.0, 20.0, 40.0])
    assert load_mold(obj).up == "z"
    assert np.ptp(load_mold(obj).vertices, axis=0) == pytest.approx([10.0, 40.0, 20.0])
    # a given --up wins over the format's convention
    assert np.ptp(load_mold(glb, up="z").vertices, axis=0) == pytest.approx([10.0, 40.0, 20.0])


def test_unknown_up_is_one_input_error(tmp_path):
    path, _ = _hull(tmp_path)
    with pytest.raises(InputError, match="--up must be one of z, -z, y, -y, x, -x"):
        load_mold(path, up="up")


def _mushroom_on_its_side(tmp_path):
    """A mushroom (stem r 6 x 16, cap R 15 x 8) lying with its stem along -x, cap at +x."""
    m = (Manifold.cylinder(16.0, 6.0, 6.0, 48) + Manifold.cylinder(8.0, 15.0, 15.0, 48).translate((0.0, 0.0, 15.0)))
    tm = molds.to_trimesh(m)
    tm.vertices = tm.vertices @ np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]).T  # z -> x
    return molds.write_stl(tm, tmp_path / "mushroom_side.stl")


def test_auto_stands_the_mushroom_on_its_cap(tmp_path):
    path = _mushroom_on_its_side(tmp_path)
    choice = choose_up(load_mold(path, work_area_mm=1e9, up="z"))
    assert choice.up == "-x"
    assert choice.undercut_mm2["-x"] == 0.0
    assert all(choice.undercut_mm2[a] > 10.0 for a in UP_AXES if a != "-x")
    # the account agrees with the mold placed on the chosen axis
    placed = load_mold(path, up=choice.up)
    assert undercut_map(placed.vertices, placed.faces).area_mm2 == 0.0
    # stem up (cap on top): the cap's underside and the stem's side, as undercut_map sees it placed so
    up_x = load_mold(path, up="x")
    assert choice.undercut_mm2["x"] == pytest.approx(undercut_map(up_x.vertices, up_x.faces).area_mm2, rel=1e-9)
    assert set(choice.as_dict()["candidates"]) == set(UP_AXES)
    assert "-x" in choice.text()


def test_auto_through_the_command_line(tmp_path):
    import subprocess
    import sys

    path = _mushroom_on_its_side(tmp_path)
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "fabsim", "thermoform", str(path), "--up", "auto", "--out", str(out),
                           "--max-area", "8", "--yield-stress", "inf", "--load-step", "4", "--pressure", "20000",
                           "--pressure-steps", "2", "--hold-steps", "1", "--no-preview"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "fabsim: --up auto chose -x: the least undercut area" in proc.stderr
    rep = json.loads((out / "report.json").read_text())
    assert rep["model"]["up"] == "-x"
    auto = rep["model"]["up_auto"]
    assert auto["chosen"] == "-x" and set(auto["candidates"]) == set(UP_AXES)
    assert auto["candidates"]["-x"]["undercut_mm2"] == 0.0
    assert rep["inputs"]["up"] == "auto"
    assert rep["undercut"]["area_mm2"] == 0.0


def test_hydrograph_pose_applies_after_up(tmp_path):
    box = trimesh.creation.box(extents=(10.0, 40.0, 20.0))
    glb = tmp_path / "tall.glb"
    box.export(glb)
    inp = HydrographInputs(model_path=str(glb), pose=(0.0, 0.0, 90.0, 0.0, 0.0, 5.0))
    mold, info = pose_model(inp, inp.frame())
    assert info["up"] == "y" and mold.up == "y"
    # stood up (40 tall), then turned 90° about z: x and y extents swap
    assert np.ptp(mold.vertices, axis=0) == pytest.approx([20.0, 10.0, 40.0])
    assert mold.bounds[0][2] == pytest.approx(5.0)


def test_a_pose_matrix_takes_no_up(tmp_path):
    path, _ = _hull(tmp_path)
    pose = tmp_path / "pose.json"
    pose.write_text(json.dumps({"matrix": np.eye(4).tolist()}))
    inp = HydrographInputs(model_path=str(path), pose_file=str(pose), up="y")
    with pytest.raises(InputError, match="drop --up y"):
        pose_model(inp, inp.frame())


def test_multi_immersion_directions_are_in_the_frame_after_up(tmp_path):
    path, _ = _hull(tmp_path)
    inp = MultiImmersionInputs(model_path=str(path), directions=[[0.0, 0.0, -1.0]], up="y")
    # straight down after --up y is, in the file, down its y axis
    assert np.allclose(inp.file_directions(inp.validate()), [[0.0, -1.0, 0.0]])
    inp = MultiImmersionInputs(model_path=str(path), directions=[[0.0, 0.0, -1.0]])
    assert np.allclose(inp.file_directions(inp.validate()), [[0.0, 0.0, -1.0]])


@pytest.mark.parametrize("argv,field", [
    (["thermoform", "m.obj"], "up"), (["hydrograph", "m.obj"], "up"), (["fit-material", "x.csv"], "up"),
    (["droplets", "drop-on-model", "--model", "m.obj"], "model_up"),
    (["device", "calibrate", "scan.ply", "--model", "m.obj"], "up")])
def test_up_on_every_command_that_loads_a_model(argv, field):
    from fabsim.app.cli.main import _join_signed_lists, build_parser

    def parse(extra):
        return getattr(build_parser().parse_args(_join_signed_lists(argv + extra)), field)

    assert parse([]) is None   # the file's own convention
    assert parse(["--up", "y"]) == "y"
    assert parse(["--up", "-z"]) == "-z"   # a choice starting with a minus sign is a value


def test_up_auto_is_for_thermoforming_only(capsys):
    from fabsim.app.cli.main import build_parser

    assert build_parser().parse_args(["thermoform", "m.obj", "--up", "auto"]).up == "auto"
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(["hydrograph", "m.obj", "--up", "auto"])
    assert exc.value.code == 2
    assert "--up" in capsys.readouterr().err
