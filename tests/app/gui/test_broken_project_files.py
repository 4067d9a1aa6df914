"""A broken .fabsim (offscreen): every malformed manifest gives one message naming the
project file and what is wrong, and the open project stays as it was (a setting of the
wrong kind used to reach the panels after the project had been replaced, and raised there)."""
from __future__ import annotations

import json
import zipfile

import pytest

pytest.importorskip("PySide6", reason="PySide6 is not installed (pip install -e '.[gui]')")
pytest.importorskip("pytestqt", reason="pytest-qt is not installed (pip install -e '.[test]')")

from tests.app.gui.gui_helpers import earth_dome

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

CASES = [  # (name, change to the manifest, files left out, words in the message)
    ("thermo_kind", lambda m: m.__setitem__("thermoform", {"max_area_mm2": "x"}), (), "thermoform.max_area_mm2"),
    ("thermo_unknown", lambda m: m.__setitem__("thermoform", {"colour": 1}), (), "thermoform.colour: no such input"),
    ("hydro_dpi", lambda m: m.__setitem__("hydrographics", {"dpi": "x"}), (), "hydrographics.dpi"),
    ("hydro_pose", lambda m: m.__setitem__("hydrographics", {"pose": [1, 2]}), (), "hydrographics.pose"),
    ("workflow", lambda m: m.__setitem__("workflow", "painting"), (), "workflow 'painting'"),
    ("vents", lambda m: m.__setitem__("vents", [{"pos": [1, 2, 3]}]), (), "missing key 'position_mm'"),
    ("directions", lambda m: m.__setitem__("directions", [[1, 2]]), (), "directions: [1, 2]"),
    ("model_key", lambda m: m["model"].pop("file"), (), "missing key 'file'"),
    ("model_scale", lambda m: m["model"].__setitem__("scale", "big"), (), "model.scale"),
    ("model_up", lambda m: m["model"].__setitem__("up", "sideways"), (), "model.up"),
    ("model_up_auto", lambda m: m["model"].__setitem__("up", "auto"), (), "model.up"),
    ("model_missing", lambda m: None, ("assets/model/earth_north_dome.obj",), "missing from the project"),
    ("version", lambda m: m.__setitem__("version", "one"), (), "version 'one'"),
]


@pytest.mark.parametrize("name,change,leave_out,words", CASES, ids=[c[0] for c in CASES])
def test_a_broken_manifest_says_what_and_keeps_the_project(window, tmp_path, name, change, leave_out, words):
    from fabsim.app.workbench.project import Placement, Project

    p = Project()
    p.load_model(earth_dome(), None, Placement(scale=30.0))
    good = p.save(tmp_path / "good.fabsim")
    with zipfile.ZipFile(good) as src:
        m = json.loads(src.read("manifest.json"))
        change(m)
        bad = tmp_path / f"{name}.fabsim"
        with zipfile.ZipFile(bad, "w") as z:
            for n in src.namelist():
                if n != "manifest.json" and n not in leave_out:
                    z.writestr(n, src.read(n))
            z.writestr("manifest.json", json.dumps(m))
    assert window.open_project(good)
    window.set_setting("max_area_mm2", 8.0)
    before = window.project.state()
    assert not window.open_project(bad)
    title, text = window.messages[-1]
    assert title == "Cannot open the project" and text.startswith(str(bad)) and words in text, text
    assert "\n" not in text
    assert window.project.state() == before and window.project.path == good
    assert window.thermo_panel.edits["max_area_mm2"].value() == 8.0
