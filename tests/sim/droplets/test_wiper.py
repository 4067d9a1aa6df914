"""The wiper of the rain-on-glass scene (thesis §2.5, Fig 2.17): a blade solid the user
moves (core DropSolids.add_blade/move_blade, sim/droplets/wiper.py), with eq 2.1 on its
velocity Δcentre/dt. A scripted path sweeps it across a row of sessile drops: the drops
it passes over leave its swept area, the others stay, volume and mesh stay sound; when
the target runs away faster than the per-step bound, the blade chases it (bounded steps
counted) and still pushes the drops instead of passing through them."""
from __future__ import annotations

import math

import numpy as np
import pytest

from fabsim import _core
from fabsim.sim.droplets.simulation import REMESH_L_MAX, REMESH_L_MIN, DropSim
from fabsim.sim.droplets.shapes import cap_mesh
from fabsim.sim.droplets.merge import rebuild_mesh
from fabsim.sim.droplets.wiper import plane_wiper

H = 0.12                      # edge length [mm]
CAP_VOLUME = 4 / 3 * math.pi * 0.8 ** 3
IN_PATH = [(-3.2, 0.0), (0.0, 0.2), (3.2, -0.2)]     # drop centres on the wiper's path (y = 0)
OFF_PATH = [(0.0, 4.0), (-3.2, -4.0)]                # and beside it
LENGTH, THICKNESS, ROUNDING = 3.0, 0.6, 0.1          # the blade [mm]; its length along y
X0, X1 = -6.0, 6.0                                   # the sweep along x [mm]


@pytest.fixture(autouse=True)
def one_thread():
    _core.set_num_threads(1)


def test_blade_signed_distance_and_kinematics():
    s = _core.DropSolids()
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])   # length along y
    k = s.add_blade([1.0, 2.0, 0.5], R, [1.0, 0.2, 0.5], 0.1)
    assert s.n_blades == 1 and s.n_solids == 1
    d = s.signed_distance(np.array([[1.0, 2.0, 0.5],        # centre: thickness 0.2 + rounding 0.1 deep
                                    [1.5, 2.0, 0.5],        # 0.5 off the centre across the thickness
                                    [1.0, 3.5, 0.5],        # 0.5 beyond the end of its length
                                    [1.0 + 0.2 + 0.3, 3.0 + 0.4, 0.5]]))  # off a rounded corner
    assert np.allclose(d, [-0.3, 0.2, 0.4, 0.5 - 0.1], atol=1e-12)
    # the velocity is Δcentre/dt; the step is bounded to max_step (the fraction taken returned)
    assert s.move_blade(k, [1.1, 2.0, 0.5], 1e-3, 0.25) == 1.0
    assert np.allclose(s.blade(k)["velocity"], [100.0, 0, 0])
    f = s.move_blade(k, [2.1, 2.0, 0.5], 1e-3, 0.25)
    assert f == pytest.approx(0.25)
    b = s.blade(k)
    assert np.allclose(b["center"], [1.35, 2.0, 0.5]) and np.allclose(b["velocity"], [250.0, 0, 0])
    with pytest.raises(ValueError):
        s.move_blade(k, [0, 0, 0], 0.0)
    with pytest.raises(ValueError):
        s.add_blade([0, 0, 0], np.ones((3, 3)), [1, 1, 1])


def _sessile_row():
    pieces = []
    for cx, cy in IN_PATH + OFF_PATH:
        V, F, _ = cap_mesh(CAP_VOLUME, 60.0, H)
        V = V + np.array([cx, cy, 0.0])
        pieces.append((V, F, np.zeros_like(V)))
    m = rebuild_mesh(pieces, [0.0] * len(pieces))
    m.rest_volume = [float(v) for v in m.volumes()]    # each drop keeps its own mesh volume
    solids = _core.DropSolids()
    solids.add_plane([0.0, 0.0, 0.0], [0.0, 0.0, 1.0])
    remesh = dict(l_min=REMESH_L_MIN * H, l_max=REMESH_L_MAX * H, patch_weight=0.5, flips=True, split_necks=True)
    sim = DropSim(m.V, m.F, dt=1e-3, gamma=1.0, solids=solids, gravity=9810.0, damping=5.0, viscosity=0.05,
                  theta_r=40.0, theta_a=80.0, contact_gain=800.0, relaxation=0.5, remesh=remesh, check_mesh=True)
    sim.mesh.rest_volume = m.rest_volume
    return sim


def _centroids(mesh):
    dv = mesh.drop_of_vertex
    return np.array([mesh.V[dv == d].mean(0) for d in range(mesh.n_drops)])


@pytest.mark.parametrize("speed", [100.0, 1000.0])
def test_wiper_pushes_the_drops_on_its_path_out_of_its_swept_area(speed):
    sim = _sessile_row()
    w = plane_wiper(sim, along=(0.0, 1.0, 0.0), start=(X0, 0.0, 0.0), length=LENGTH, thickness=THICKNESS,
                    rounding=ROUNDING, height=1.6, sink=0.3)
    v0 = float(sum(sim.mesh.volumes()))
    off0 = _centroids(sim.mesh)[len(IN_PATH):]
    T = (X1 - X0) / speed
    w.set_target((X0, 0.0, 0.0), 0.0)
    w.set_target((X1, 0.0, 0.0), T)
    n_steps = int(round(max(T, (X1 - X0) / (w.max_step / sim.dt)) / sim.dt)) + 100
    for _ in range(n_steps):
        sim.step()
        assert np.isfinite(sim.mesh.V).all()
    m = sim.mesh
    # the blade got where it was sent, never faster than its bound
    assert np.allclose(w.center[:2], [X1, 0.0], atol=1e-9)
    assert w.max_speed_mm_s <= w.max_step / sim.dt * (1 + 1e-9)
    if speed * sim.dt > w.max_step:
        assert w.steps_bounded > 0.5 * (X1 - X0) / w.max_step   # it chased the target for most of the way
    else:
        assert w.steps_bounded == 0
    assert w.drop_pushes > 0
    # nothing is left in the swept area: the blade's footprint from X0 to X1
    half_len = LENGTH / 2
    ht = THICKNESS / 2
    inside = (m.V[:, 0] > X0 - ht) & (m.V[:, 0] < X1 + ht) & (np.abs(m.V[:, 1]) < half_len)
    assert not inside.any(), f"{inside.sum()} drop vertices left in the swept area at {m.V[inside][:3]}"
    # the drops it passed over were pushed ahead of it (they merge into one pile there)
    c = _centroids(m)
    pushed = c[np.abs(c[:, 1]) < half_len]
    assert len(pushed) >= 1 and (pushed[:, 0] > X1 + ht).all(), c
    # the drops beside its path were left where they were
    for p in off0:
        assert np.min(np.linalg.norm(c[:, :2] - p[:2], axis=1)) < 0.1, (p, c)
    assert m.n_drops == len(OFF_PATH) + len(pushed)
    # volume kept (all drops together: the pushed ones merged), mesh sound after every step
    drift = abs(float(sum(m.volumes())) / v0 - 1.0)
    print(f"\nwiper at {speed:g} mm/s: {w.drop_pushes} drop-steps pushed, {w.steps_bounded}/{w.steps} steps "
          f"bounded, volume drift {drift:.2e}, {sim.health_bad_steps} steps with a fold")
    assert drift < 0.01
    hw = sim.health_worst
    assert hw["non_manifold_edges"] == 0 and hw["inconsistent_edges"] == 0, hw
    assert hw["degenerate_faces"] == 0 and hw["non_finite_vertices"] == 0, hw
    # a folded pair at a fast-moving contact line can appear for a step (the engine's known
    # limit at moving contact lines, README); the fold repair removes it: rare and gone at the end
    assert sim.health_bad_steps <= 0.02 * n_steps, (sim.health_bad_steps, hw)
    assert _core.drop_mesh_health(m)["inverted_faces"] == 0
    assert sim.topology["merges_postponed"] == 0
