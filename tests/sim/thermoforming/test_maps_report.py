"""The maps in a thermoforming run's outputs: report.json's `undercut` is the
placed mold's analytic undercut (a mushroom: the stem's side and the cap's
underside), `web` is there with its figures, and undercut.png and web.png are
written and listed."""
from __future__ import annotations

import json
import math

import pytest
from manifold3d import Manifold

from tests import molds
from fabsim.sim.thermoforming.inputs import ThermoformInputs
from fabsim.sim.thermoforming.pipeline import run_thermoform

N = 32


def test_report_and_images_of_a_mushroom_run(tmp_path):
    r, stem, R, cap = 6.0, 12.0, 14.0, 6.0
    solid = Manifold.cylinder(stem + 1.0, r, r, N) + Manifold.cylinder(cap, R, R, N).translate((0.0, 0.0, stem))
    path = molds.write_stl(solid, tmp_path / "mushroom.stl")
    inputs = ThermoformInputs(mold_path=str(path), max_area_mm2=16.0, pressure_steps=4, hold_steps=2, dpi=50,
                              preview=True, no_vents=True)
    run_thermoform(inputs, tmp_path / "out")
    rep = json.loads((tmp_path / "out" / "report.json").read_text())
    poly = 0.5 * N * math.sin(2 * math.pi / N)
    side = N * 2 * r * math.sin(math.pi / N) * stem
    assert rep["undercut"]["area_mm2"] == pytest.approx(side + poly * (R * R - r * r), rel=1e-6)
    web = rep["web"]
    assert web["gap_mm"] == pytest.approx(1.5 * inputs.thickness_mm)
    assert (web["area_mm2"] > 0) == (web["highest_at_mm"] is not None) == (web["triangles"] > 0)
    assert {"preview.png", "undercut.png", "web.png"} <= set(rep["files"])
    assert all((tmp_path / "out" / f).is_file() for f in ("undercut.png", "web.png"))
