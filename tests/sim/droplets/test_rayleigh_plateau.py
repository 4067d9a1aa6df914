"""Water drops (thesis ch. 2, issue 6): the Rayleigh–Plateau instability of a liquid column.

The surface-only model accelerates each surface point by (γ/dt)·Δx (the curvature flow's
displacement added to the velocity, §2.3.2), so a column mode r = r0 + ε cos kz obeys
ε'' = (γ/dt)(1/r0² − k²) ε: modes longer than 2πr0 grow (Plateau's criterion, as for real
jets), shorter ones do not, and the growth rate rises monotonically with the wavelength.
A real jet's fastest mode, λ = 9.01 r (Rayleigh), comes from the inertia of the flow inside
the column, which makes long modes heavy; the model has no interior, so it has no such
maximum. The faucet's drop spacing is therefore reported against 9.01 r (mean and spread),
not asserted; what is asserted is the model's own dispersion relation and Plateau's cutoff.
"""
import math

import numpy as np
import pytest

from fabsim import _core
from fabsim.sim.bench.droplets import column_mode_growth
from fabsim.sim.droplets.inputs import DropletInputs
from fabsim.sim.droplets.simulation import droplets


@pytest.fixture(autouse=True)
def one_thread():
    _core.set_num_threads(1)


@pytest.fixture(scope="module")
def modes():
    # λ / 2πr: 0.7 (shorter than Plateau's cutoff), Rayleigh's fastest 9.01/2π = 1.434, 3
    return {q: column_mode_growth(q) for q in (0.7, 9.01 / (2 * math.pi), 3.0)}


def test_modes_shorter_than_the_circumference_do_not_grow(modes):
    g = modes[0.7]
    assert g["growth_model_1_s"] == 0.0
    assert g["amplitude_max"] <= 1.001 * g["amplitude_start"] and g["amplitude_end"] < 0.5 * g["amplitude_start"]


@pytest.mark.parametrize("q", [9.01 / (2 * math.pi), 3.0])
def test_longer_modes_grow_at_the_models_rate(modes, q):
    g = modes[q]
    assert g["amplitude_end"] > 5 * g["amplitude_start"]
    assert g["growth_measured_1_s"] == pytest.approx(g["growth_model_1_s"], rel=0.1)


def test_the_models_fastest_mode_is_the_longest_not_rayleighs(modes):
    assert modes[3.0]["growth_measured_1_s"] > 1.1 * modes[9.01 / (2 * math.pi)]["growth_measured_1_s"]


def test_faucet_reports_the_drop_spacing_against_9_01_r():
    r = droplets(DropletInputs(scene="faucet", frames=120))
    e = r.report.data["error"]
    assert e["main_drops"] >= 5 and e["drop_gaps"] == e["main_drops"] - 1
    assert e["rayleigh_plateau_wavelength_mm"] == pytest.approx(9.01 * 0.3)
    for k in ("drop_spacing_mean_mm", "drop_spacing_std_mm", "drop_column_length_mean_mm", "drop_column_length_std_mm"):
        assert np.isfinite(e[k]) and e[k] >= 0
    # volume conservation: the main drops' column lengths add up to at most the column
    length = r.report.data["inputs"]["resolved"]["column_length"]
    assert e["drop_column_length_mean_mm"] * e["main_drops"] <= length + 4 / 3 * 0.3
    assert any("9.01 r" in w for w in r.report.data["warnings"])
