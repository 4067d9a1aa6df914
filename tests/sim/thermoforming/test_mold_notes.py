"""The mold's loading remarks reach the thermoforming report: the ones that are
warnings (here: UVs but no texture, so the pattern will be blank) as warnings,
every remark under mesh.mold_notes. (The pipeline once read a `warnings`
attribute the mold did not have, and dropped them all.)"""
from pathlib import Path

import numpy as np

from tests import molds
from fabsim.sim import model_io
from fabsim.sim.thermoforming.inputs import ThermoformInputs
from fabsim.sim.thermoforming.pipeline import thermoform

COARSE = dict(max_area_mm2=16.0, pressure_steps=6, hold_steps=1, dpi=50, preview=False, threads=1)
BLANK = "mesh has UVs but no texture: the pattern will be blank"


def _dome_with_uvs_but_no_texture(path: Path) -> Path:
    """A closed dome (r 20 mm) as OBJ with a (u,v) per vertex and no material."""
    m = molds.to_trimesh(molds.hemisphere_solid(20.0, 48))
    v, f = np.asarray(m.vertices), np.asarray(m.faces)
    uv = np.c_[v[:, 0] / 40 + 0.5, v[:, 1] / 40 + 0.5]
    lines = [f"v {a:.6f} {b:.6f} {c:.6f}" for a, b, c in v] + [f"vt {a:.6f} {b:.6f}" for a, b in uv]
    lines += [f"f {a + 1}/{a + 1} {b + 1}/{b + 1} {c + 1}/{c + 1}" for a, b, c in f]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_blank_pattern_remark_is_a_warning_of_the_mold(tmp_path):
    mold = model_io.load_mold(_dome_with_uvs_but_no_texture(tmp_path / "dome.obj"))
    assert mold.colour_source == "none"
    assert BLANK in mold.notes and mold.warnings == [BLANK]


def test_capping_is_a_note_not_a_warning(tmp_path):
    mold = model_io.load_mold(molds.hemisphere_shell_open_base(tmp_path / "shell.stl"))
    assert any(n.startswith("capped 1 open base loop") for n in mold.notes) and mold.warnings == []


def test_thermoform_reports_the_molds_warnings_and_notes(tmp_path):
    path = _dome_with_uvs_but_no_texture(tmp_path / "dome.obj")
    rep = thermoform(ThermoformInputs(mold_path=str(path), **COARSE)).report.data
    assert f"mold: {BLANK}" in rep["warnings"]
    assert rep["mesh"]["mold_notes"] == [BLANK]
    assert "print_pattern" in rep["operators"]["left_out"]
