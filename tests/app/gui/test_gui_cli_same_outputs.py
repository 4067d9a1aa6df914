"""A GUI run and a command-line run of the same small job write the same folder
(offscreen): the same files, no subfolder either way, and report.json with the same
keys at every depth; the GUI's own files (app/workbench/runs.py GUI_OWN_FILES) sit
beside, and nothing else does."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("PySide6", reason="PySide6 is not installed (pip install -e '.[gui]')")
pytest.importorskip("pytestqt", reason="pytest-qt is not installed (pip install -e '.[test]')")

from tests.app.gui.gui_helpers import wait_for_run  # noqa: E402  (after the importorskips)

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


def _files(folder) -> set[str]:
    return {p.relative_to(folder).as_posix() for p in Path(folder).rglob("*") if p.is_file()}


def _keys(d: dict, prefix: str = "") -> set[str]:
    """Every key of a report, nested ones as a.b.c (into dicts, not lists)."""
    out = set()
    for k, v in d.items():
        out.add(prefix + k)
        if isinstance(v, dict):
            out |= _keys(v, f"{prefix}{k}.")
    return out


def _same_folder(gui_dir, cli_dir, kind: str) -> None:
    from fabsim.app.workbench.runs import GUI_OWN_FILES

    gui, cli = _files(gui_dir), _files(cli_dir)
    assert "report.json" in cli
    assert cli <= gui, f"the GUI's {kind} run lacks {sorted(cli - gui)}"
    assert gui - cli <= set(GUI_OWN_FILES[kind]), f"undocumented GUI files: {sorted(gui - cli - set(GUI_OWN_FILES[kind]))}"
    rg = json.loads((Path(gui_dir) / "report.json").read_text())
    rc = json.loads((Path(cli_dir) / "report.json").read_text())
    assert _keys(rg) == _keys(rc), (sorted(_keys(rg) - _keys(rc)), sorted(_keys(rc) - _keys(rg)))
    assert rg.get("files") == rc.get("files")


def _cli(*argv) -> None:
    from fabsim.app.cli.main import main

    assert main([*map(str, argv), "--quiet"]) == 0


def test_thermoforming_gui_and_cli_write_the_same_folder(qtbot, window, tmp_path):
    from fabsim.app.workbench.project import Placement
    from tests.app.gui.gui_helpers import COARSE, earth_dome

    assert window.import_model(earth_dome(), None, Placement(scale=30.0))
    for k, v in COARSE.items():
        window.set_setting(k, v)
    assert window.run_thermoforming()
    wait_for_run(qtbot, window)
    _cli("thermoform", earth_dome(), "--scale", 30, "--max-area", 16, "--pressure-steps", 4, "--hold-steps", 2,
         "--dpi", 50, "--no-preview", "--out", tmp_path / "cli")
    gui = window.project.results_dir
    assert {"air_pockets_faces.npz", "step_positions.npz"} <= _files(gui)  # the GUI's own
    _same_folder(gui, tmp_path / "cli", "thermoforming")


def test_hydrographics_gui_and_cli_write_the_same_folders(qtbot, window, tmp_path):
    """The single dip (with its preview images, as the command line's default) and a
    multi-immersion run of two directions."""
    from fabsim.app.workbench.project import Placement
    from fabsim.resources import model_path

    sphere = str(model_path("earth", "earth_sphere.obj"))
    assert window.import_model(sphere, None, Placement(scale=30.0))
    window.workflow_actions["hydrographics"].trigger()
    window.hydro_panel.dpi.setValue(30)
    assert window.run_hydrographics()
    wait_for_run(qtbot, window)
    _cli("hydrograph", sphere, "--scale", 30, "--dpi", 30, "--out", tmp_path / "dip")
    _same_folder(window.project.hydro_results_dir, tmp_path / "dip", "hydrographics")

    t = np.radians(10.0)
    window.add_direction([np.cos(t), 0.0, -np.sin(t)])
    window.add_direction([-np.cos(t), 0.0, -np.sin(t)])
    assert window.run_multi_immersion()
    wait_for_run(qtbot, window)
    dirs = ";".join(",".join(repr(float(c)) for c in d) for d in window.project.directions)
    _cli("hydrograph", sphere, "--scale", 30, "--dpi", 30, "--directions", dirs,
         "--film-model", window.directions_panel.mi_model.currentText(), "--out", tmp_path / "multi")
    _same_folder(window.project.multi.folder, tmp_path / "multi", "multi-immersion")


def test_drops_gui_and_cli_write_the_same_folder(qtbot, window, tmp_path):
    window.drops_panel.scene.setCurrentText("sessile")
    window.drops_panel.frames.setValue(5)
    assert window.run_drops()
    wait_for_run(qtbot, window)
    _cli("droplets", "sessile", "--frames", 5, "--out", tmp_path / "cli")
    _same_folder(window.last_run_dir, tmp_path / "cli", "drops")
