"""Contact-angle hysteresis pins a drop on a tilted plate (thesis §2.3.3, eq 2.8; §2.5 Fig 2.17).

A sessile drop (1 mm equal-volume radius, started as an 80° cap) rests on the plane z = 0 with
gravity tilted by α in the y-z plane (the same as a plate tilted by α). Inside the hysteresis
band θr ≤ θ ≤ θa eq 2.8 gives no force, and the contact line must stay put: the drop leans
(front angle up, back angle down) but does not move until its front reaches θa and its back θr.

The analytic reference is Furmidge's relation ρ g V sin α_c = σ w (cos θr − cos θa). In this
surface-only model the curvature flow (eq 2.5) gives every free vertex the velocity γ Δ_S x per
step, an acceleration (γ/dt) Δ_S x = −2 (γ/dt) κ n, and the lumped mass of a vertex is its mixed
area; integrated over the free surface that is a contact-line force (γ/dt) ∮ cos θ m dl against
gravity on the free area A. Furmidge in the model's units is therefore

    g A sin α_c = (γ/dt) w (cos θr − cos θa),       (γ [mm²/s], dt [s], g [mm/s²], A [mm²], w [mm])

(the form g V sin α_c = γ w Δcos does not balance in these units). With the thesis' damping
μ = 0.4/s (§2.3.1: 0.3-0.5) the measured critical tilt brackets it: the 1 mm drop is held at 20°
and slides at 25° (Furmidge 23.1°), the 0.7 mm drop 30° / 35° (Furmidge 33.9°; w and A measured on
the mesh after the first step; with the π/4 of a cosine angle distribution, 17.9° and 26.0°, the
brackets miss). The damping matters: the surface carries only the part of the
tangential gravity normal to it into its shape; the part along the surface streams the free
vertices downhill over the drop (relaxation and remeshing put them back) and μ takes it, so a
larger μ holds the drop longer (measured, README: μ = 5/s: 30-40°, 20/s: 60-70°, 50/s: > 80°).

g = 500 mm/s² (not 9810) so that Furmidge's tilt is a measurable 20-35° for 1 and 0.7 mm drops: at
9810 mm/s², γ = 1 mm²/s and dt = 1 ms it is about 1°.
"""
import math

import numpy as np
import pytest

from fabsim import _core
from fabsim.sim.droplets.inputs import PIN_SPEED_MM_S
from fabsim.sim.droplets.simulation import REMESH_L_MAX, REMESH_L_MIN, DropSim
from fabsim.sim.droplets.shapes import cap_mesh

G = 500.0          # |g| [mm/s²]
DT = 1e-3          # [s]
GAMMA = 1.0        # γ of eq 2.4 [mm²/s]
MU = 0.4           # μ of eq 2.3 [1/s], the thesis' 0.3-0.5: the critical tilt depends on it (docstring)
EDGE = 0.15        # target edge [mm]: coarse, a few hundred vertices
STEPS = 1500       # 1.5 s simulated
START_ANGLE = 80.0

_runs = {}


def tilted_drop(tilt_deg, theta_r=60.0, theta_a=100.0, steps=STEPS, radius=1.0, edge=EDGE, initial_speed=0.0,
                pin_speed=PIN_SPEED_MM_S):
    """Run the drop (equal-volume sphere radius `radius` [mm]) on the plane tilted by tilt_deg (downhill: −y). Returns a dict of the
    contact-line centroid's y over time (every 50 steps), the front (downhill) and back mean
    contact angles over time, the contact-line width w across the slope at the start, the
    free area A at the start and the mesh's bad steps. initial_speed: every vertex starts moving
    downhill at this speed [mm/s]; pin_speed: the pin's speed limit [mm/s] (eq 2.8 band)."""
    key = (tilt_deg, theta_r, theta_a, steps, radius, edge, initial_speed, pin_speed)
    if key in _runs:
        return _runs[key]
    _core.set_num_threads(1)
    volume = 4 / 3 * math.pi * radius ** 3
    V, F, _ = cap_mesh(volume, START_ANGLE, edge)
    solids = _core.DropSolids()
    solids.add_plane([0.0, 0.0, 0.0], [0.0, 0.0, 1.0])
    a = math.radians(tilt_deg)
    sim = DropSim(V, F, dt=DT, gamma=GAMMA, solids=solids, gravity=G, gravity_dir=(0.0, -math.sin(a), -math.cos(a)),
                  damping=MU, viscosity=0.05, theta_r=theta_r, theta_a=theta_a, contact_gain=1000.0 * radius,
                  relaxation=0.5, check_mesh=True, pin_speed=pin_speed,
                  remesh=dict(l_min=REMESH_L_MIN * edge, l_max=REMESH_L_MAX * edge, patch_weight=0.5, flips=True,
                              split_necks=True))
    sim.mesh.rest_volume = [volume]
    sim.mesh.velocity = np.tile([0.0, -initial_speed, 0.0], (sim.mesh.n_vertices, 1))
    out = dict(t=[], y=[], front=[], back=[])
    out["y0"] = float(V[np.abs(V[:, 2]) < 1e-9, 1].mean())   # the cap's base, on the plane
    for k in range(steps):
        sim.step()
        if k == 0:
            att = np.asarray(sim.mesh.attached).astype(bool)
            out["A"] = float(np.asarray(sim.mesh.mixed_areas())[~att].sum())
            ids, _ = sim.contact_angles()
            out["w"] = float(np.ptp(sim.mesh.V[ids, 0]))
        if (k + 1) % 50 == 0:
            ids, ang = sim.contact_angles()
            P = sim.mesh.V[ids]
            yc, half = P[:, 1].mean(), np.ptp(P[:, 1]) / 2
            out["t"].append(sim.t)
            out["y"].append(float(yc))
            out["front"].append(float(ang[P[:, 1] < yc - 0.7 * half].mean()))
            out["back"].append(float(ang[P[:, 1] > yc + 0.7 * half].mean()))
    out["bad_steps"] = sim.health_bad_steps
    out["base_radius"] = out["w"] / 2
    for k in ("y", "front", "back"):
        out[k] = np.asarray(out[k])
    _runs[key] = out
    return out


def furmidge_tilt_deg(run, theta_r=60.0, theta_a=100.0):
    """Furmidge's critical tilt in the model's units (module docstring)."""
    s = (GAMMA / DT) * run["w"] * (math.cos(math.radians(theta_r)) - math.cos(math.radians(theta_a))) / (G * run["A"])
    return math.degrees(math.asin(min(s, 1.0)))


def moved(run):
    """How far the contact line's centroid went downhill after the first 0.05 s [mm]."""
    return float(run["y"][0] - run["y"][-1])


def moved_late(run):
    """How far it went downhill in the second half of the run [mm]: zero once the line is held."""
    half = len(run["y"]) // 2
    return float(run["y"][half] - run["y"][-1])


def test_drop_below_the_critical_tilt_stays_put_with_its_angles_in_the_band():
    r = tilted_drop(15.0)
    assert r["bad_steps"] == 0
    # the contact line did not move: well below 1 % of the base radius over 1.5 s
    assert abs(moved(r)) < 0.01 * r["base_radius"]
    assert np.ptp(r["y"]) < 0.01 * r["base_radius"]
    # the angles stayed in [θr, θa] (1.5° for the measurement: the sessile test's spread)
    for side in ("front", "back"):
        assert np.all(r[side] > 60.0 - 1.5) and np.all(r[side] < 100.0 + 1.5)
    # and the drop is not simply undisturbed: gravity leans it, front up, back down
    assert r["front"][-1] - r["back"][-1] > 10.0
    assert r["front"][-1] > START_ANGLE > r["back"][-1]


def test_drop_slides_above_the_critical_tilt_and_without_hysteresis():
    steep = tilted_drop(30.0)
    assert moved(steep) > 1.0 * steep["base_radius"]
    # its line moved because it left the band: front beyond θa, back below θr
    assert steep["front"].max() > 100.0 and steep["back"].min() < 60.0
    # θr = θa: no band, nothing pins the line, the drop slides at the tilt that held it above
    none = tilted_drop(15.0, theta_r=80.0, theta_a=80.0)
    assert moved(none) > 1.0 * none["base_radius"]


@pytest.mark.parametrize("radius,edge,held_deg,slid_deg", [(1.0, 0.15, 20.0, 25.0), (0.7, 0.1, 30.0, 35.0)])
def test_critical_tilt_brackets_furmidge(radius, edge, held_deg, slid_deg):
    held = tilted_drop(held_deg, radius=radius, edge=edge)
    slid = tilted_drop(slid_deg, radius=radius, edge=edge)
    # held: the line creeps while the drop settles (up to 2 % of its radius), then stays
    assert abs(moved(held)) < 0.05 * held["base_radius"]
    assert abs(moved_late(held)) < 0.002 * held["base_radius"]
    assert held["bad_steps"] == 0
    # slid: it slides, and keeps sliding
    assert moved(slid) > 0.3 * slid["base_radius"]
    assert moved_late(slid) > 0.1 * slid["base_radius"]
    # the measured bracket holds Furmidge's tilt in the model's units (about 21.5° for the
    # 1 mm drop, 33.5° for the 0.7 mm one: sin α_c ∝ w/A ∝ 1/r), within ±12 % and ±8 %
    # of the brackets' middles
    alpha_f = furmidge_tilt_deg(held)
    print(f"\nr = {radius} mm: w = {held['w']:.3f} mm, A = {held['A']:.3f} mm², Furmidge {alpha_f:.1f}°, "
          f"held at {held_deg}°, slid at {slid_deg}°")
    assert held_deg < alpha_f < slid_deg


def test_a_line_sliding_faster_than_the_pin_speed_is_not_stopped_by_the_pin():
    """The pin holds a line at rest (above: the same drop at rest on 15° is held); a drop already
    running down the plate at 300 mm/s is not stopped dead inside the band — stopping it undid
    0.3 mm of slide in one step and folded the mesh at the line in rain-on-glass — it slides on
    (μ = 0.4/s barely slows it in 0.6 s), mesh intact. With the pin unlimited the line is held
    while the drop above it runs on."""
    coasts = tilted_drop(15.0, initial_speed=300.0, steps=600)
    stopped = tilted_drop(15.0, initial_speed=300.0, pin_speed=math.inf, steps=600)
    travel = lambda r: r["y0"] - r["y"][-1]
    assert coasts["bad_steps"] == 0
    assert travel(coasts) > 0.8 * 300.0 * 0.6          # ≥ 80 % of v·t: the line runs with the drop
    assert travel(stopped) < 0.2 * travel(coasts)
