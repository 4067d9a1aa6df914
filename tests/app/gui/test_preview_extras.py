"""Simulation preview extras (offscreen): the air-pocket and trapped-air colour
maps, the 3D step scrubber, and the error-against-run-time plot from a
bench.json."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("PySide6", reason="PySide6 is not installed (pip install -e '.[gui]')")
pytest.importorskip("pytestqt", reason="pytest-qt is not installed (pip install -e '.[test]')")
from tests import molds

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


def test_air_pocket_map_and_step_scrubber(qtbot, window, tmp_path):
    from fabsim.app.workbench.scrubber import StepScrubber
    from fabsim.sim.ply_io import read_ply_fields

    dish = molds.dish(tmp_path / "dish.stl")
    assert window.import_model(str(dish)), window.messages
    for k, v in dict(max_area_mm2=16.0, pressure_steps=10, hold_steps=2, dpi=50, preview=False,
                     no_vents=True).items():
        window.set_setting(k, v)
    assert window.run_thermoforming()
    qtbot.waitUntil(lambda: not window.is_running(), timeout=60000)
    qtbot.wait(50)
    assert not window.messages, window.messages
    rep = window.project.report
    x, f, fields = window.viewport.sheet
    assert fields["air_pocket"].shape == (len(f),) and fields["trapped_air"].shape == (len(f),)
    # air trapped over the cavity (no vents): the map marks those triangles, at the dish's centre
    tr = fields["trapped_air"] > 0
    assert rep["air_pockets"]["first_pass"]["trapped_volume_at_end_mm3"] > 100 and tr.sum() > 5
    c = x[f[tr]].mean(axis=1)
    assert np.hypot(c[:, 0], c[:, 1]).max() < 17.0
    assert (fields["air_pocket"][tr] > 0).all()   # trapped air sits in a detected pocket
    tp = window.thermo_panel
    tp.field.setCurrentIndex(tp.field.findData("trapped_air"))
    assert window.viewport.field == "trapped_air"
    # the step scrubber: the residual plot's slider shows each step's shape
    steps = rep["steps"]
    sl = window.plot_panel.slider
    assert window.scrubber is not None and len(window.scrubber) == len(steps) == sl.maximum() + 1
    sl.setValue(0)
    x0, f0, flds0 = window.viewport.sheet
    assert np.abs(x0[:, 2].max() - steps[0]["clamp_z_mm"]) < 1.0   # the first loading step: near the clamp
    assert "area_stretch" in flds0 and flds0["area_stretch"].shape == (len(f0),)
    assert abs(np.median(flds0["area_stretch"]) - 1.0) < 0.05
    mid = len(steps) // 2
    sl.setValue(mid)
    assert np.allclose(window.viewport.sheet[0], window.scrubber.frame(mid)[0])
    sl.setValue(sl.maximum())   # the end: the formed sheet with every field again
    xe, fe, fle = window.viewport.sheet
    xp, _, _ = read_ply_fields(Path(window.project.results_dir) / "formed_sheet.ply")
    assert "trapped_air" in fle and np.allclose(xe, xp)
    assert np.abs(window.scrubber.frame(len(steps) - 1)[0] - xp).max() < 1e-3
    # saved and reopened: the scrubber and the map come back
    path = tmp_path / "dish.fabsim"
    assert window.save_as(path)
    from fabsim.app.gui.window import MainWindow

    w2 = MainWindow(restore_layout=False)
    qtbot.addWidget(w2)
    assert w2.open_project(path), w2.messages
    assert w2.scrubber is not None and len(w2.scrubber) == len(steps)
    assert "air_pocket" in w2.viewport.sheet[2]
    assert isinstance(StepScrubber.open(w2.project.results_dir), StepScrubber)
    w2.project.dirty = False
    w2.close()


def test_error_against_run_time_from_bench_json(window, tmp_path):
    pts = []
    for case, errs in (("hencky", [(0.4, 3e-2), (1.6, 8e-3), (6.0, 2e-3)]), ("refine", [(2.0, 0.1), (9.0, 0.04)])):
        for rt, e in errs:
            pts.append({"pipeline": "thermoform", "case": case, "case_title": case.title(), "label": f"{rt} s",
                        "parameters": {}, "runtime_s": rt, "error": e, "error_kind": f"{case} error",
                        "reference": "analytic", "details": {}})
    pts.append({"pipeline": "droplets", "case": "speed", "label": "x", "runtime_s": 1.0, "error": None,
                "error_kind": "none", "reference": "", "details": {}})   # no error: not on a log-log plot
    f = tmp_path / "bench.json"
    f.write_text(json.dumps(pts))
    assert window.load_bench(str(f))
    bp = window.bench_panel
    assert set(bp.series) == {"thermoform/hencky", "thermoform/refine"}
    xs, ys = bp.curves["thermoform/hencky"].getData()
    assert np.allclose(10 ** np.asarray(xs), [0.4, 1.6, 6.0]) and np.allclose(10 ** np.asarray(ys), [3e-2, 8e-3, 2e-3])
    assert bp.plot.getPlotItem().ctrl.logXCheck.isChecked() and bp.plot.getPlotItem().ctrl.logYCheck.isChecked()
    assert "2 cases, 5 points" in bp.info.text()
    # a file that is not a bench.json: one message naming it, the plot kept
    bad = tmp_path / "notbench.json"
    bad.write_text(json.dumps({"steps": []}))
    assert not window.load_bench(str(bad))
    assert "notbench.json" in window.messages[-1][1] and set(bp.series) == {"thermoform/hencky", "thermoform/refine"}
