"""Scan calibration on synthetic depth scans of the bundled models: 0.5 mm
noise, 5 % outliers, partial views; pose error <= 1.5 mm and <= 1 deg
(thesis §3.4.2), and a clear failure when the object is not in the scan."""
import json
import subprocess
import sys

import numpy as np
import pytest

from fabsim.devices import calibration as C
from fabsim.sim.errors import InputError

from tests.devices.calib_cases import BOX_SYMMETRIES, ONE_VIEW, TWO_VIEWS, axis_tilt_deg, errors, scene


def test_dome_fused_partial_scan(tmp_path):
    """The earth dome (scaled to 60 mm, its open base capped as printed), hanging
    tilted over the film, seen from one side by a moved camera. Its rotation
    about its own axis is not measurable from the shape and is reported so."""
    model, _, _, T, pts = scene("dome", tmp_path, euler=(170.0, 8.0, 25.0), eyes=TWO_VIEWS, seed=1)
    assert model.capped_loops == 1
    res = C.calibrate(pts, model)
    Te = np.array(res["matrix"])
    e_t, _ = errors(model, T, Te)
    assert e_t <= 1.5
    assert axis_tilt_deg(T, Te) <= 1.0
    [ax] = res["uncertainty"]["unobservable_rotation_axes"]
    assert abs(np.dot(ax["axis_film"], T[:3, :3] @ [0, 0, 1])) > 0.95   # about the dome's axis
    assert "symmetric" in res["warnings"][0]
    assert res["residual"]["object_rms_mm"] < 0.8 and res["residual"]["markers_used"] == 4
    assert res["lowest_point_above_water_mm"] == pytest.approx(8.0, abs=1.0)


def test_spot_single_view(tmp_path):
    """An asymmetric model (Spot, 150 mm), one view: the full pose, no symmetry to hide behind."""
    model, _, _, T, pts = scene("spot", tmp_path, euler=(100.0, 15.0, -60.0), eyes=ONE_VIEW, seed=2)
    res = C.calibrate(pts, model)
    e_t, e_r = errors(model, T, np.array(res["matrix"]))
    assert e_t <= 1.5 and e_r <= 1.0
    assert not res["warnings"]


def test_spot_cropped_partial_view(tmp_path):
    """One view with the object's half x < 10 mm cut off (within 60 mm of its
    axis): the first search round explains half the points, the second (shifted
    starts) finds the pose."""
    def crop(p):
        near = np.linalg.norm(p[:, :2] - [10.0, -15.0], axis=1) < 60
        return ~near | (p[:, 0] > 10.0)
    model, _, _, T, pts = scene("spot", tmp_path, euler=(100.0, 15.0, -60.0), eyes=ONE_VIEW, seed=2, crop=crop)
    res = C.calibrate(pts, model)
    e_t, e_r = errors(model, T, np.array(res["matrix"]))
    assert e_t <= 1.5 and e_r <= 1.0


def test_box_cropped_partial_view(tmp_path):
    """One view and a third of the box cut off the scan (a clamp in the way)."""
    def crop(p):
        near = np.linalg.norm(p[:, :2] - [10.0, -15.0], axis=1) < 45
        return ~near | (p[:, 0] > 0.0)
    model, _, _, T, pts = scene("box", tmp_path, euler=(20.0, -30.0, 40.0), eyes=ONE_VIEW, seed=2, crop=crop)
    res = C.calibrate(pts, model)
    e_t, e_r = errors(model, T, np.array(res["matrix"]), BOX_SYMMETRIES)
    assert e_t <= 1.5 and e_r <= 1.0


def test_scan_without_the_object(tmp_path):
    model, _, _, T, pts = scene("spot", tmp_path, include_object=False)
    with pytest.raises(C.CalibrationError, match="the scan does not contain the object 'spot_triangulated'"):
        C.calibrate(pts, model, scan_name="scan.ply")


def test_scan_without_markers(tmp_path):
    model, _, _, T, _ = scene("spot", tmp_path)
    from fabsim.devices.scan_synth import synthesize_scan
    pts, _ = synthesize_scan(model.mesh, T, pyramids=[], eyes=ONE_VIEW, seed=1)
    with pytest.raises(C.CalibrationError, match="pyramid markers are not found in the scan|need at least 3 of the frame's 4 pyramids"):
        C.calibrate(pts, model)


def test_markers_file(tmp_path):
    f = tmp_path / "m.json"
    f.write_text('{"units": "mm", "pyramids": [{"base_centre_mm": [0, 0, 10]}, {"base_centre_mm": [50, 0, 10]}]}')
    with pytest.raises(InputError, match="need at least 3 pyramids"):
        C.load_markers(f)
    f.write_text('{"pyramids": [{"base": 1}]}')
    with pytest.raises(InputError, match="not a markers file"):
        C.load_markers(f)


def test_scan_of_another_object(tmp_path):
    """The dome in the scan, the box as the model (and a box scanned for the cow): no good fit,
    a clear message. (Not a box scanned for the dome: the dome's capped flat base, Ø60 mm,
    explains a 50 × 35 mm box face and its edges — 72 % of the points within 2 mm.)"""
    model_box, *_ = scene("box", tmp_path)
    _, _, _, _, pts = scene("dome", tmp_path, euler=(20.0, -30.0, 40.0))
    with pytest.raises(C.CalibrationError, match="does not contain the object 'box'"):
        C.calibrate(pts, model_box)
    model_spot, *_ = scene("spot", tmp_path)
    _, _, _, _, pts = scene("box", tmp_path, euler=(20.0, -30.0, 40.0))
    with pytest.raises(C.CalibrationError, match="does not contain the object 'spot_triangulated'"):
        C.calibrate(pts, model_spot)


def test_scan_formats_and_bad_files(tmp_path):
    pts = np.random.default_rng(0).normal(size=(500, 3)) * 30
    for ext, save in ((".ply", C.save_ply), (".pcd", C.save_pcd), (".xyz", C.save_xyz)):
        f = tmp_path / f"s{ext}"
        save(f, pts)
        assert np.allclose(C.load_scan(f), pts, atol=1e-3)
    (tmp_path / "nan.xyz").write_text("nan nan nan\n" + "\n".join("1 2 3" for _ in range(300)))
    assert len(C.load_scan(tmp_path / "nan.xyz")) == 300
    (tmp_path / "m.xyz").write_text("1 2 3\n4 five 6\n")
    with pytest.raises(InputError, match="line 2: expected numbers"):
        C.load_scan(tmp_path / "m.xyz")
    (tmp_path / "b.pcd").write_text("VERSION 0.7\nFIELDS x y z\nDATA binary\n")
    with pytest.raises(InputError, match="not supported: save the cloud as ASCII PCD"):
        C.load_scan(tmp_path / "b.pcd")
    (tmp_path / "few.xyz").write_text("1 2 3\n")
    with pytest.raises(InputError, match="only 1 finite points"):
        C.load_scan(tmp_path / "few.xyz")
    with pytest.raises(InputError, match="scan file not found"):
        C.load_scan(tmp_path / "none.ply")
    with pytest.raises(InputError, match="unknown scan format"):
        C.load_scan(_touch(tmp_path / "a.doc"))


def _touch(p):
    p.write_text("x")
    return p


def fabsim(*args, cwd):
    return subprocess.run([sys.executable, "-m", "fabsim", *map(str, args)], cwd=cwd, capture_output=True,
                          text=True, timeout=120)


def test_cli_calibrate_writes_the_hydrograph_pose_file(tmp_path):
    """A box seen from one camera, through `fabsim device calibrate`."""
    model, path, scale, T, pts = scene("box", tmp_path, euler=(20.0, -30.0, 40.0), eyes=ONE_VIEW, seed=1)
    C.save_pcd(tmp_path / "scan.pcd", pts)
    r = fabsim("device", "calibrate", tmp_path / "scan.pcd", "--model", path, "--scale", scale, "--out",
               tmp_path / "cal", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    pose = tmp_path / "cal" / "pose.json"
    data = json.loads(pose.read_text())
    e_t, e_r = errors(model, T, np.array(data["matrix"]), BOX_SYMMETRIES)   # a box is 180° symmetric
    assert e_t <= 1.5 and e_r <= 1.0
    u = data["uncertainty"]
    assert u["centre_std_norm_mm"] < 1.0 and u["rotation_std_deg"] < 1.0 and not u["unobservable_rotation_axes"]
    assert "calibration: object RMS" in r.stderr
    from fabsim.sim.hydrographics.placement import read_pose_file
    m = read_pose_file(str(pose))["matrix"]
    assert np.allclose(m, data["matrix"])
    # bad input: one line, nothing written
    r = fabsim("device", "calibrate", tmp_path / "nope.ply", "--model", path, "--out", tmp_path / "cal2",
               cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "scan file not found" in r.stderr
    assert not (tmp_path / "cal2").exists()
    r = fabsim("device", "calibrate", tmp_path / "scan.pcd", "--model", path, "--viewpoint", "1,2",
               "--out", tmp_path / "cal3", cwd=tmp_path)
    assert r.returncode == 2 and "--viewpoint must be X,Y,Z" in r.stderr and not (tmp_path / "cal3").exists()


def test_seams_and_per_corner_vertices_are_not_holes(tmp_path):
    """A closed model whose reader keeps a vertex per UV-seam side (spot's OBJ) or per face
    corner (an STL box) has no hole to cap; the dome's open base is still one."""
    from tests.devices.calib_cases import box_file

    spot = C.load_model("resources/models/spot/spot_triangulated.obj", scale=60.0)
    assert spot.capped_loops == 0
    box = C.load_model(box_file(tmp_path))
    assert box.capped_loops == 0
    dome = C.load_model("resources/models/earth/earth_north_dome.obj", scale=60.0)
    assert dome.capped_loops == 1
