"""Water drops (thesis ch. 2): stiff and extreme cases. Each must finish with finite,
consistent results (or stop with a clear message); the report's `bounded` section names
what the run had to bound. The thesis itself admits (§2.6) that large steps may not
converge and sharp solids are unstable: these tests pin down what fabsim does there.
"""

import numpy as np
import pytest

from fabsim import _core
from fabsim.sim.droplets.inputs import DropletInputs
from fabsim.sim.droplets.simulation import droplets


@pytest.fixture(autouse=True)
def one_thread():
    _core.set_num_threads(1)


def finite_and_closed(r):
    d = r.report.data
    assert d["ok"]
    assert np.isfinite(r.V).all()
    assert d["error"]["non_manifold_edges"] == 0
    assert d["error"]["mesh_health_worst"]["non_finite_vertices"] == 0
    assert "bounded" in d and set(d["bounded"]) >= {"eta_capped_for_explicit_laplacian", "cg_unconverged_steps",
                                                    "collapses_refused", "folded_triangles_repaired"}
    return d


def test_surface_tension_times_dt_100x_default():
    # γ dt = 0.1 mm² against edges of 0.15 mm: the implicit flow (eq 2.5) stays stable
    r = droplets(DropletInputs(scene="sessile", surface_tension=100.0, edge_length=0.15, frames=80,
                               contact_angle=90.0))
    d = finite_and_closed(r)
    # the curvature impulses (γ κ ~ 100 mm/s) make it ring instead of settle: only finite,
    # closed, volume kept and CG converged are asked for
    assert d["error"]["volume_relative_drift_final"] < 2e-2
    assert d["bounded"]["cg_unconverged_steps"] == 0


def test_drop_of_a_few_dozen_triangles():
    r = droplets(DropletInputs(scene="two-drops", edge_length=0.6, frames=60))
    d = finite_and_closed(r)
    assert d["mesh"]["triangles_over_time"][0] <= 2 * 80
    assert d["error"]["final_drops"] >= 1


@pytest.mark.parametrize("angle", [0.0, 180.0])
def test_contact_angle_0_and_180(angle):
    r = droplets(DropletInputs(scene="sessile", contact_angle=angle, edge_length=0.15, frames=120))
    d = finite_and_closed(r)
    e = d["error"]
    assert e["volume_relative_drift_final"] < 1e-2
    if angle == 0.0:   # complete wetting: it spreads (wider and flatter than the 65° start)
        assert e["base_radius_mm"] > r.history["base_radius"][0]
        assert e["height_mm"] < r.history["height"][0]
    else:              # 180°: it beads up, the contact patch shrinks
        assert e["base_radius_mm"] < r.history["base_radius"][0]
        assert e["height_mm"] > r.history["height"][0]


def test_two_drops_colliding_at_10x_the_usual_speed():
    r = droplets(DropletInputs(scene="two-drops", impact_speed=200.0, edge_length=0.15, frames=60))
    d = finite_and_closed(r)
    # they merge; at 10x speed the flattened sheet may tear apart again (reflexive separation)
    assert d["topology"]["merges"] >= 1 and d["error"]["final_drops"] >= 1
    assert d["error"]["volume_relative_drift_final"] < 1e-2


def test_drops_on_a_sharp_edged_solid(tmp_path):
    import trimesh

    cube = trimesh.creation.box(extents=(3.0, 3.0, 3.0))
    path = tmp_path / "cube.stl"
    cube.export(path)
    r = droplets(DropletInputs(scene="drop-on-model", model=str(path), drops=3, edge_length=0.15, radius=0.5,
                               frames=80, seed=2))
    d = finite_and_closed(r)
    assert d["error"]["final_drops"] >= 1
    assert d["error"]["volume_relative_drift_final"] < 2e-2
