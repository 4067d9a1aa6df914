"""Calibration panel (offscreen): a synthetic depth scan of a box with the
frame's pyramid markers (tests/devices/calib_cases.py; 0.5 mm noise, 5 %
outliers), registered in the worker thread; residual map, pose and uncertainty
shown; pose JSON saved in the form `fabsim hydrograph --pose-file` reads and
used as the hydrographics pose; a scan without the object gives one clear
message."""
from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("PySide6", reason="PySide6 is not installed (pip install -e '.[gui]')")
pytest.importorskip("pytestqt", reason="pytest-qt is not installed (pip install -e '.[test]')")

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

from tests.devices import calib_cases as cases  # noqa: E402  (after the importorskips)


def _run(qtbot, window, panel):
    assert panel.run()
    qtbot.waitUntil(lambda: not window.is_running(), timeout=120000)
    qtbot.wait(50)


def test_register_a_scan_show_residuals_save_and_use_the_pose(qtbot, window, tmp_path):
    from fabsim.devices import calibration as C
    from fabsim.sim.hydrographics.placement import read_pose_file

    model, path, scale, T_true, pts = cases.scene("box", tmp_path)
    scan = tmp_path / "scan.pcd"
    C.save_pcd(scan, pts)
    p = window.calibration_panel
    p.scan_edit.setText(str(scan))
    p.model_edit.setText(path)
    _run(qtbot, window, p)
    assert not window.messages, window.messages
    oc = p.outcome
    T = np.asarray(oc.result["matrix"])
    e_t, e_r = cases.errors(model, T_true, T, cases.BOX_SYMMETRIES)
    print(f"box, one view: pose error {e_t:.2f} mm, {e_r:.2f}°")
    assert e_t <= 1.5 and e_r <= 1.0
    # the residual map: object points near the 0.5 mm noise, water and outliers left grey (NaN)
    r, obj = oc.residual_mm, oc.near_object
    assert len(r) == len(oc.points_film) and obj.sum() > 500
    assert np.median(r[obj]) < 1.0 and np.isnan(r).mean() > 0.05
    assert np.isfinite(r[~obj & np.isfinite(r)]).all()   # marker points carry a residual too
    # shown in the viewport (the offscreen stand-in keeps what it was given)
    vp_pts, vp_r, vp_model = window.viewport.scan
    assert vp_pts is oc.points_film and vp_r is r and len(vp_model[0]) == len(model.mesh.vertices)
    txt = p.summary.text()
    assert "object RMS" in txt and "uncertainty: centre ±" in txt and "rotation (xyz)" in txt
    # save: the JSON hydrograph --pose-file reads, with the same matrix
    out = p.save_pose(str(tmp_path / "saved" / "pose.json"))
    assert out is not None and np.allclose(read_pose_file(str(out))["matrix"], T)
    assert json.loads(out.read_text())["residual"]["object_rms_mm"] == oc.result["residual"]["object_rms_mm"]
    assert not list((tmp_path / "saved").glob(".*.tmp"))
    assert p.use_pose() and window.hydro_panel.pose_file() == str(out)
    # the project keeps the pose file (a copy in assets/pose/) and the panel's inputs
    window.hydro_panel.dpi.setValue(75)
    window.hydro_panel.model.setCurrentText("viscous")
    proj = tmp_path / "posed.fabsim"
    assert window.save_as(proj)
    before = window.project.state()
    out.unlink()   # the original may go: the project holds its copy
    from fabsim.app.gui.window import MainWindow

    w2 = MainWindow(restore_layout=False)
    qtbot.addWidget(w2)
    assert w2.open_project(proj), w2.messages
    hp = w2.hydro_panel
    assert hp.dpi.value() == 75 and hp.model.currentText() == "viscous"
    assert hp.pose_file() and np.allclose(read_pose_file(hp.pose_file())["matrix"], T)
    assert w2.project.state() == before and not w2.project.dirty
    w2.close()


def test_scan_without_the_object_says_so(qtbot, window, tmp_path):
    from fabsim.devices import calibration as C

    model, path, scale, T_true, pts = cases.scene("box", tmp_path, include_object=False)
    scan = tmp_path / "empty.xyz"
    C.save_xyz(scan, pts)
    p = window.calibration_panel
    p.scan_edit.setText(str(scan))
    p.model_edit.setText(path)
    _run(qtbot, window, p)
    assert len(window.messages) == 1
    title, text = window.messages[0]
    assert title == "calibration failed" and "empty.xyz" in text and "does not contain the object" in text
    assert p.outcome is None and not p.save_button.isEnabled()
