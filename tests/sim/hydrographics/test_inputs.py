"""Hydrographics input handling: the calibration pose file, and bad input (a
pose outside the film, an object that never reaches the water or is larger
than the film, degenerate or flipped normals): one clear error, nothing written."""
from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from fabsim.sim import model_io
from fabsim.app.cli.main import main as cli_main
from fabsim.sim.errors import InputError
from fabsim.sim.hydrographics.inputs import HydrographInputs
from fabsim.sim.hydrographics.pipeline import hydrograph, run_hydrograph
from fabsim.sim.hydrographics.placement import pose_model

FAST = dict(dpi=10, depth_step_mm=2.0, film_model="stokes", preview=False)


@pytest.fixture(scope="module")
def box_path(tmp_path_factory):
    p = tmp_path_factory.mktemp("hydro_in") / "box.stl"
    trimesh.creation.box((40.0, 30.0, 20.0)).export(p)
    return p


def _write_mesh(path, V, F):
    trimesh.Trimesh(V, F, process=False).export(path)
    return str(path)


def test_pose_file_matrix_matches_pose_options(tmp_path, box_path):
    pose = (30.0, -10.0, 45.0, 12.0, -20.0, 3.0)
    inp = HydrographInputs(model_path=str(box_path), pose=pose)
    a, _ = pose_model(inp, inp.frame())
    # the same placement as a measured rigid transform model -> film
    raw = np.asarray(trimesh.load(box_path, process=False).vertices)
    R = model_io.rotation_xyz(pose[:3])
    q = raw @ R.T
    lo, hi = q.min(axis=0), q.max(axis=0)
    t = np.array([pose[3] - 0.5 * (lo[0] + hi[0]), pose[4] - 0.5 * (lo[1] + hi[1]), pose[5] - lo[2]])
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = R, t
    pf = tmp_path / "pose.json"
    pf.write_text(json.dumps({"matrix": M.tolist()}))
    inp2 = HydrographInputs(model_path=str(box_path), pose_file=str(pf))
    b, info = pose_model(inp2, inp2.frame())
    assert np.allclose(a.vertices, b.vertices, atol=1e-9)
    assert info["source"] == str(pf)
    # the --pose form inside a file
    pf.write_text(json.dumps({"rotation_deg": list(pose[:3]), "translation_mm": list(pose[3:])}))
    c, _ = pose_model(inp2, inp2.frame())
    assert np.allclose(a.vertices, c.vertices, atol=1e-9)


def test_pose_file_bad(tmp_path, box_path):
    pf = tmp_path / "p.json"
    cases = [("{not json", "not a readable JSON"), (json.dumps([1, 2]), "JSON object"),
             (json.dumps({"matrix": [[1, 0, 0, 0], [0, 2, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}), "not a rigid"),
             (json.dumps({"pose": [0, 0, 0, 0, 0]}), "6 finite numbers"),
             (json.dumps({"matrix": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, -30], [0, 0, 0, 1]]}), "below the water"),
             (json.dumps({"rotation": [0, 0, 0]}), "needs 'matrix'")]
    for text, msg in cases:
        pf.write_text(text)
        with pytest.raises(InputError, match=msg):
            hydrograph(HydrographInputs(model_path=str(box_path), pose_file=str(pf), **FAST))
    with pytest.raises(InputError, match="pose file not found"):
        hydrograph(HydrographInputs(model_path=str(box_path), pose_file=str(tmp_path / "none.json"), **FAST))


def test_bad_poses_and_sizes(box_path):
    p = str(box_path)
    with pytest.raises(InputError, match="outside the film"):
        hydrograph(HydrographInputs(model_path=p, pose=(0, 0, 0, 100, 0, 0), **FAST))
    with pytest.raises(InputError, match="outside the film"):
        hydrograph(HydrographInputs(model_path=p, pose=(0, 0, 0, 0, 70, 0), film_frame="circle:80", **FAST))
    with pytest.raises(InputError, match="never reaches the water"):
        hydrograph(HydrographInputs(model_path=p, pose=(0, 0, 0, 0, 0, 500), **FAST))
    with pytest.raises(InputError, match="never goes fully under"):
        hydrograph(HydrographInputs(model_path=p, pose=(0, 0, 0, 0, 0, 390), **FAST))
    with pytest.raises(InputError, match="never reaches the water"):
        hydrograph(HydrographInputs(model_path=p, dip_speed_mm_s=0.0, **FAST))
    with pytest.raises(InputError, match="larger than the film"):
        hydrograph(HydrographInputs(model_path=p, film_size_mm=(40, 100), **FAST))


def test_degenerate_and_flipped_normals(tmp_path):
    box = trimesh.creation.box((40.0, 30.0, 20.0))
    V, F = np.asarray(box.vertices), np.asarray(box.faces)
    inside_out = _write_mesh(tmp_path / "inside_out.ply", V, F[:, ::-1])
    with pytest.raises(InputError, match="flipped normals: every face points inwards"):
        hydrograph(HydrographInputs(model_path=inside_out, **FAST))
    F1 = F.copy()
    F1[3] = F1[3, ::-1]
    one = _write_mesh(tmp_path / "one_flipped.ply", V, F1)
    with pytest.raises(InputError, match="not consistently oriented"):
        hydrograph(HydrographInputs(model_path=one, **FAST))
    # a sliver face with three collinear corners: no normal
    Vd = np.vstack([V, 0.5 * (V[F[0, 0]] + V[F[0, 1]])])
    m = len(V)
    Fd = np.vstack([F[1:], [[F[0, 0], m, F[0, 2]], [m, F[0, 1], F[0, 2]], [F[0, 0], F[0, 1], m]]])
    deg = _write_mesh(tmp_path / "degenerate.ply", Vd, Fd)
    with pytest.raises(InputError, match="degenerate faces"):
        hydrograph(HydrographInputs(model_path=deg, **FAST))


def test_cli_bad_input_one_line_nothing_written(tmp_path, box_path, capsys):
    out = tmp_path / "o"
    box = trimesh.creation.box((40.0, 30.0, 20.0))
    flipped = _write_mesh(tmp_path / "f.ply", np.asarray(box.vertices), np.asarray(box.faces)[:, ::-1])
    for argv in ([str(box_path), "--pose", "0,0,0,150,0,0"], [str(box_path), "--pose", "0,0,0,0,0,1000"],
                 [str(box_path), "--film-size", "30x30"], [flipped],
                 [str(box_path), "--pose-file", str(tmp_path / "missing.json")]):
        rc = cli_main(["hydrograph", *argv, "--out", str(out), "--quiet", "--dpi", "10"])
        err = capsys.readouterr().err.strip()
        assert rc == 2 and not out.exists(), argv
        assert len(err.splitlines()) == 1 and err, (argv, err)


def test_outputs(tmp_path, box_path):
    from PIL import Image

    out = tmp_path / "box"
    rep = run_hydrograph(HydrographInputs(model_path=str(box_path), pose=(20, 0, 0, 0, 0, 0), dpi=20,
                                          depth_step_mm=1.0, preview=True), out)
    for name in ("pattern.png", "pattern_cmyk.tif", "stretch.png", "report.json"):
        assert (out / name).is_file(), name
    with Image.open(out / "pattern_cmyk.tif") as im:
        assert im.mode == "CMYK" and abs(im.info["dpi"][0] - 20) < 0.01
        assert im.size == (round(210 / 25.4 * 20), round(297 / 25.4 * 20))
    with Image.open(out / "stretch.png") as im:
        # physical size of the film: lattice pixels at their own DPI
        w_mm = im.size[0] / im.info["dpi"][0] * 25.4
        assert abs(w_mm - 210) < 2.0
    if "preview.png" in rep["files"]:
        assert (out / "coverage.png").is_file()
    assert rep["coverage"]["fraction"] > 0.5
    assert {"steps", "film_model", "stretch", "coverage", "theta", "pixel_map"} <= set(rep)
    # a plain run: auto, and the tilted box's edges stretch Stokes past its limit
    fm = rep["film_model"]
    assert fm["requested"] == "auto" and fm["stokes_stretch_rate_max"] > fm["stokes_stretch_limit"]
    assert fm["used"] == "viscous" and rep["ok"] is True
