"""The GUI's settings forms take their defaults, ranges and tooltips from the input
dataclasses' metadata (sim/options.py); the Hydrographics panel's cheaper start is a
named preset ('preview'), the pipeline's own values the 'print' preset."""
from __future__ import annotations

from fabsim.app.gui.panels import SETTINGS
from fabsim.app.workbench.project import HYDRO_PRESETS, Placement
from fabsim.sim.droplets.inputs import DropletInputs
from fabsim.sim.hydrographics.inputs import HydrographInputs, MultiImmersionInputs
from fabsim.sim.options import default_of, help_text, meta, preview_preset
from fabsim.sim.thermoforming.inputs import ThermoformInputs


def test_thermoforming_form_shows_the_dataclass_defaults_and_ranges(window):
    edits = window.thermo_panel.edits
    assert set(edits) == {name for name, *_ in SETTINGS}
    for name, spin in edits.items():
        d = default_of(ThermoformInputs, name)
        assert spin.value() == d == window.project.setting(name), name
        r = meta(ThermoformInputs, name).range
        assert r.contains(spin.minimum()) and r.contains(spin.maximum()), (name, spin.minimum(), spin.maximum())
        assert help_text(ThermoformInputs, name, show_default=False) in spin.toolTip()
    assert window.thermo_panel.preview_box.isChecked() == default_of(ThermoformInputs, "preview")


def test_import_form_and_placement_defaults(window):
    ip = window.import_panel
    assert Placement() == Placement(*(default_of(ThermoformInputs, n) for n in ("units", "scale", "rotate_deg",
                                                                               "offset_mm")))
    assert ip.units.currentText() == default_of(ThermoformInputs, "units")
    assert [ip.units.itemText(i) for i in range(ip.units.count())] == list(meta(ThermoformInputs, "units").choices)
    assert ip.scale.value() == default_of(ThermoformInputs, "scale")
    assert ip.placement() == Placement()


def test_all_settings_table_has_a_tooltip_per_input(window):
    t = window.all_settings_panel
    for row, name in enumerate(t.names):
        assert help_text(ThermoformInputs, name, show_default=False) in t.table.item(row, 0).toolTip(), name


def test_hydrographics_preview_is_a_named_preset(window):
    hp = window.hydro_panel
    preview = preview_preset(HydrographInputs)
    assert preview == {"dpi": 50} and HYDRO_PRESETS["print"] == {"dpi": default_of(HydrographInputs, "dpi")}
    # the start: the preview preset, shown as such
    assert hp.preset.currentData() == "preview" and hp.dpi.value() == preview["dpi"]
    assert hp.model.currentText() == default_of(HydrographInputs, "film_model") == "auto"
    assert [hp.model.itemText(i) for i in range(hp.model.count())] == list(meta(HydrographInputs, "film_model").choices)
    assert hp.pose() == default_of(HydrographInputs, "pose")
    # the print preset: the pipeline's (and the command line's) 300 dpi
    hp.preset.setCurrentIndex(hp.preset.findData("print"))
    hp.preset.activated.emit(hp.preset.currentIndex())
    assert hp.dpi.value() == default_of(HydrographInputs, "dpi") == window.project.hydro_settings["dpi"]
    assert hp.preset.currentData() == "print"
    hp.dpi.setValue(75)  # neither preset
    assert window.project.hydro_settings["dpi"] == 75 and hp.preset.currentData() is None
    r = meta(HydrographInputs, "dpi").range
    assert r.contains(hp.dpi.minimum()) and r.contains(hp.dpi.maximum())


def test_drops_run_is_a_preview_of_the_scene(window):
    frames = window.drops_panel.frames
    assert frames.value() == preview_preset(DropletInputs)["frames"]
    assert "frames to simulate" in frames.toolTip() and "sessile" in frames.toolTip()


def test_multi_immersion_preview_film_is_named(window):
    dp = window.directions_panel
    opt = meta(MultiImmersionInputs, "film_model")
    assert [dp.mi_model.itemText(i) for i in range(dp.mi_model.count())] == list(opt.choices)
    assert dp.mi_model.currentText() == preview_preset(MultiImmersionInputs)["film_model"] == opt.preview
    assert default_of(MultiImmersionInputs, "film_model") in dp.mi_model.toolTip()
