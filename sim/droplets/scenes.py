"""The thesis' drop scenes (§2.5): initial meshes, solids, and what each scene measures.

Each builder takes the resolved parameters `p` (scene defaults overridden by the user's
inputs, one place: `SCENE_DEFAULTS` in droplets.py) and returns a `Scene`: the drops
(V, F, velocities), the solids, per-scene operator settings and callbacks that run at each
step (spawning rain, removing drops that fell off) and measure each frame and the end.
Units: mm, s, mm/s², degrees.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from fabsim import _core

from fabsim.sim.errors import InputError
from fabsim.sim.droplets.merge import rebuild_mesh, split_into_drops
from fabsim.sim.droplets.shapes import stitch_rings, cap_mesh, contact_base_radius, fit_sphere, sphere_mesh, spherical_cap
from fabsim.sim.model_io import load_mold


@dataclass
class Scene:
    pieces: list                       # [(V, F, vel)] one per drop
    solids: object | None = None       # _core.DropSolids or None
    contact: tuple | None = None       # (θr, θa) degrees, None: no contact-angle operator
    gravity_dir: tuple = (0.0, 0.0, -1.0)
    volume_correction: str | None = None  # override of the user's mode (shrinking sphere: none)
    inertia: bool = True
    hooks: list = field(default_factory=list)   # callables(sim) at the start of each step
    frame_measure: Callable | None = None       # (sim, history) -> None
    final_measure: Callable | None = None       # (sim, history, err, report) -> None
    notes: dict = field(default_factory=dict)   # scene facts for the report's inputs
    operators_off: dict = field(default_factory=dict)  # name -> why (scene-specific)


def sphere_piece(radius, edge, center, velocity=(0.0, 0.0, 0.0)):
    V, F = sphere_mesh(radius, edge, center)
    return V, F, np.tile(np.asarray(velocity, float), (len(V), 1))


def capsule_piece(radius, length, edge, rng, amplitude):
    """A liquid column along z: a cylinder of `radius` and `length` with hemispherical ends,
    its radius perturbed by white noise of relative `amplitude` (the seed of the
    Rayleigh–Plateau break-up). Latitude rings about `edge` apart along the meridian, each
    with about 2πρ/edge vertices, stitched ring to ring (the same construction as the
    sessile cap): every triangle is near-equilateral, so the noise cannot fold one (a 4-way
    subdivided trimesh capsule had slivers 100× shorter than `edge`)."""
    arc = math.pi * radius / 2
    total = 2 * arc + length
    K = max(4, math.ceil(total / edge))
    verts, rings = [], []
    for k in range(K + 1):
        t = total * k / K
        if t <= arc:                      # bottom hemisphere, from its pole
            psi = t / radius
            rho, z = radius * math.sin(psi), -length / 2 - radius * math.cos(psi)
        elif t >= arc + length:           # top hemisphere, to its pole
            psi = (total - t) / radius
            rho, z = radius * math.sin(psi), length / 2 + radius * math.cos(psi)
        else:
            rho, z = radius, t - arc - length / 2
        n = 1 if k in (0, K) else max(6, round(2 * math.pi * rho / edge))
        az = (np.arange(n) + 0.5 * (k % 2)) * 2 * math.pi / n
        ids = list(range(len(verts), len(verts) + n))
        verts.extend(np.c_[rho * np.cos(az), rho * np.sin(az), np.full(n, z)] if n > 1 else [[0.0, 0.0, z]])
        rings.append((ids, np.mod(az, 2 * math.pi)))
    tris = []
    for (ia, aa), (ib, ab) in zip(rings[:-1], rings[1:]):
        tris += stitch_rings(ia, aa, ib, ab)
    V = np.asarray(verts, float)
    F = np.asarray(tris, np.int32)
    c = V[F].mean(axis=1)
    axis = np.c_[np.zeros(len(c)), np.zeros(len(c)), np.clip(c[:, 2], -length / 2, length / 2)]
    nrm = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    flip = np.einsum("ij,ij->i", nrm, c - axis) < 0
    F[flip] = F[flip][:, ::-1]
    side = np.abs(V[:, 2]) <= length / 2 + 1e-9
    scale = 1 + amplitude * rng.standard_normal(len(V)) * side
    V[:, 0] *= scale
    V[:, 1] *= scale
    return V, F, np.zeros_like(V)


def slab_mesh(center, size, normal_tilt_deg):
    """Closed box mesh (a glass plate) of `size` (sx, sy, thickness), rotated about x by the
    tilt, centred at `center`."""
    import trimesh

    m = trimesh.creation.box(extents=size)
    m.apply_transform(trimesh.transformations.rotation_matrix(math.radians(normal_tilt_deg), [1, 0, 0]))
    m.apply_translation(center)
    return np.asarray(m.vertices, float), np.asarray(m.faces, np.int32)


# ---------------------------------------------------------------- the scenes

def shrinking_sphere(p, inp):
    V, F = sphere_mesh(inp.radius, p["edge_length"])
    r0 = float(np.linalg.norm(V - V.mean(0), axis=1).mean())
    gamma = p["surface_tension"]

    def frame(sim, h):
        Vn = sim.mesh.V
        r = float(np.linalg.norm(Vn - Vn.mean(0), axis=1).mean())
        ref2 = r0 ** 2 - 4 * gamma * sim.t
        h.setdefault("radius", []).append(r)
        h.setdefault("radius_reference", []).append(math.sqrt(ref2) if ref2 > 0 else 0.0)

    def final(sim, h, err, report):
        t = np.asarray(h["t"])
        r = np.asarray(h["radius"])
        ref2 = r0 ** 2 - 4 * gamma * t
        keep = ref2 > (r0 / 2) ** 2   # the verification range of eq 2.4
        e = np.abs(r[keep] - np.sqrt(ref2[keep])) / np.sqrt(ref2[keep]) if keep.any() else np.zeros(1)
        err.update(radius_relative_error_max=float(e.max()), r0_mm=r0, radius_final_mm=h["radius"][-1],
                   radius_reference_final_mm=h["radius_reference"][-1],
                   volume_relative_change=float(h["volume"][-1] / h["volume0"] - 1.0))
        if h["radius_reference"][-1] > r0 / 2 + 1e-9:
            report.warn(f"the run stopped at r = {h['radius'][-1]:.3g} mm, before r0/2: "
                        "the radius check covers only part of the range")

    off = {n: "pure curvature flow: the radius is compared with eq 2.4's r² = r0² − 4γt, which has no "
              "inertia, solid or volume constraint" for n in ("external_forces", "contact_angle", "volume_correction")}
    off["merging"] = "one drop"
    return Scene(pieces=[(V, F, np.zeros_like(V))], volume_correction="none", inertia=False,
                 frame_measure=frame, final_measure=final, operators_off=off, notes=dict(r0_mm=r0))


def _plane_solids(normal=(0.0, 0.0, 1.0)):
    s = _core.DropSolids()
    s.add_plane([0.0, 0.0, 0.0], list(normal))
    return s


def _cap_measures(sim, h):
    _, ang = sim.last_angles
    Vn = sim.mesh.V
    h.setdefault("contact_angle", []).append(float(np.mean(ang)) if len(ang) else float("nan"))
    h.setdefault("height", []).append(float(Vn[:, 2].max()) if len(Vn) else 0.0)
    h.setdefault("base_radius", []).append(contact_base_radius(sim))


def _cap_final(theta, volume_fn):
    def final(sim, h, err, report):
        Vn = sim.mesh.V
        if len(Vn) == 0:
            err.update(contact_angle_target_deg=theta, drop_vanished=True)
            report.warn("the drop vanished")
            return
        vol = float(sum(sim.mesh.volumes()))
        ids, ang = sim.contact_angles()
        free = sim.mesh.attached == 0
        c, R = fit_sphere(Vn[free]) if free.sum() >= 4 else (np.zeros(3), 0.0)
        fit_angle = math.degrees(math.acos(float(np.clip(-c[2] / R, -1, 1)))) if R > 0 else None
        ref = spherical_cap(vol, theta)
        speed = float(np.linalg.norm(sim.mesh.velocity, axis=1).max())
        err.update(contact_angle_target_deg=theta,
                   contact_angle_measured_deg=float(np.mean(ang)) if len(ang) else None,
                   contact_angle_measured_spread_deg=float(np.ptp(ang)) if len(ang) else None,
                   contact_angle_sphere_fit_deg=fit_angle, sphere_fit_radius_mm=R, cap_radius_reference_mm=ref["R"],
                   height_mm=float(Vn[:, 2].max()), height_reference_mm=ref["h"],
                   base_radius_mm=h["base_radius"][-1], base_radius_reference_mm=ref["a"],
                   contact_points=int(len(ids)), max_speed_mm_s=speed)
        if speed > 0.05 * volume_fn():
            report.warn(f"the drop is still moving at the end (max speed {speed:.3g} mm/s): not at rest")
    return final


def sessile(p, inp):
    theta = inp.contact_angle
    volume = 4 / 3 * math.pi * inp.radius ** 3
    init = inp.initial_angle
    if init is None:  # start away from the target so the contact line has to move
        init = theta + 25.0 if theta <= 90.0 else theta - 25.0
    init = float(np.clip(init, 20.0, 160.0))
    V, F, _ = cap_mesh(volume, init, p["edge_length"])
    return Scene(pieces=[(V, F, np.zeros_like(V))], solids=_plane_solids(), contact=p["contact"],
                 frame_measure=_cap_measures, final_measure=_cap_final(theta, lambda: inp.radius),
                 notes=dict(initial_angle=init, volume_mm3=volume), operators_off={"merging": "one drop"})


def two_drops(p, inp):
    r, h = inp.radius, p["edge_length"]
    gap = 0.2 * r
    v = p["impact_speed"]
    a = sphere_piece(r, h, (-(r + gap / 2), 0, 0), (v, 0, 0))
    b = sphere_piece(r, h, (r + gap / 2, 0, 0), (-v, 0, 0))
    t_contact = gap / (2 * v)

    def final(sim, h_, err, report):
        Vn = sim.mesh.V
        d = np.linalg.norm(Vn - Vn.mean(0), axis=1)
        r_ref = (2 ** (1 / 3)) * r
        drops = np.asarray(h_["drops"])
        t = np.asarray(h_["t"])
        merged_at = float(t[np.argmax(drops == 1)]) if (drops == 1).any() else None
        err.update(final_drops=int(sim.mesh.n_drops), merged_at_s=merged_at, contact_time_reference_s=t_contact,
                   radius_mean_over_equal_volume_sphere=float(d.mean() / r_ref),
                   radius_spread_relative=float(np.ptp(d) / r_ref))

    return Scene(pieces=[a, b], final_measure=final, notes=dict(contact_time_s=t_contact, gap_mm=gap),
                 operators_off={"contact_angle": "no solid in the scene",
                                "solid_contact": "no solid in the scene"})


def hydrophilic_impact(p, inp):
    r, h = inp.radius, p["edge_length"]
    theta = inp.contact_angle if inp.contact_angle_given else 30.0
    z0 = r + 0.3 * r
    piece = sphere_piece(r, h, (0, 0, z0), (0, 0, -p["impact_speed"]))
    vol = 4 / 3 * math.pi * r ** 3
    return Scene(pieces=[piece], solids=_plane_solids(), contact=p["contact"] if inp.contact_angle_given
                 else (theta, theta), frame_measure=_cap_measures, final_measure=_cap_final(theta, lambda: r),
                 notes=dict(contact_angle=theta, volume_mm3=vol, start_height_mm=z0),
                 operators_off={"merging": "one drop"})


def _random_drops(rng, n, sample, r_range, h, velocity, avoid=()):
    """Up to n spheres of radius in r_range at centres from sample(rng), none overlapping
    another or the boxes in `avoid` [(lo, hi)]."""
    pieces, placed = [], []
    tries = 0
    while len(pieces) < n and tries < 50 * n:
        tries += 1
        r = rng.uniform(*r_range)
        c = np.asarray(sample(rng), float)
        if any(np.linalg.norm(c - c2) < r + r2 + 0.1 for c2, r2 in placed):
            continue
        if any(np.all(c + r + 0.05 > lo) and np.all(c - r - 0.05 < hi) for lo, hi in avoid):
            continue
        placed.append((c, r))
        pieces.append(sphere_piece(r, h, c, velocity))
    return pieces


def _box_sampler(lo, hi):
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return lambda rng: rng.uniform(lo, hi)


def _removal_hook(z_min):
    """Drops whose top fell below z_min left the scene (dripped off the plate)."""
    def hook(sim):
        m = sim.mesh
        if m.n_drops == 0 or m.n_vertices == 0:
            return
        lo, hi = _core.drop_bounds(m)
        gone = np.flatnonzero(hi[:, 2] < z_min)
        if len(gone) == 0:
            return

        pieces, rest = split_into_drops(m)
        keep = [d for d in range(m.n_drops) if d not in set(gone.tolist())]
        sim.mesh = rebuild_mesh([pieces[d] for d in keep], [rest[d] for d in keep])
        sim.dripped = getattr(sim, "dripped", 0) + len(gone)
    return hook


def _spawn_hook(rng, every, per, sample, r_range, h, velocity, limit):
    """Rain: every `every` steps up to `per` new drops appear at sample(rng) (not inside
    another drop's box), until `limit` drops have been spawned."""
    state = dict(spawned=0)

    def hook(sim):
        if sim.steps % every or state["spawned"] >= limit:
            return
        m = sim.mesh
        avoid = list(zip(*_core.drop_bounds(m))) if m.n_drops else []
        new = _random_drops(rng, min(per, limit - state["spawned"]), sample, r_range, h, velocity, avoid)
        if not new:
            return

        pieces, rest = split_into_drops(m)
        sim.mesh = rebuild_mesh(pieces + new, rest + [0.0] * len(new))
        # drop k of the rebuilt mesh is piece k; a new drop keeps its own mesh volume
        vols = sim.mesh.volumes()
        sim.mesh.rest_volume = list(rest) + [float(v) for v in vols[len(pieces):]]
        state["spawned"] += len(new)
        sim.spawned = state["spawned"]
    return hook


def _crowd_final(sim, h, err, report):
    err.update(final_drops=int(sim.mesh.n_drops), dripped_off=int(getattr(sim, "dripped", 0)),
               spawned=int(getattr(sim, "spawned", 0)))
    ids, ang = sim.contact_angles()
    if len(ang):
        err.update(contact_angle_measured_mean_deg=float(np.mean(ang)), contact_angle_measured_min_deg=float(np.min(ang)),
                   contact_angle_measured_max_deg=float(np.max(ang)))


def lotus_leaf(p, inp):
    rng = np.random.default_rng(inp.seed)
    tilt = p["tilt_deg"]
    n = (0.0, -math.sin(math.radians(tilt)), math.cos(math.radians(tilt)))
    solids = _plane_solids(n)
    h = p["edge_length"]
    L = 1.5 * math.sqrt(p["drops"]) * 2 * inp.radius
    pieces = _random_drops(rng, p["drops"], _box_sampler([-L / 2, -L / 2, 2 * inp.radius],
                                                         [L / 2, L / 2, 2 * inp.radius + L / 2]),
                           (0.6 * inp.radius, inp.radius), h, (0, 0, -p["impact_speed"]))
    theta = inp.contact_angle if inp.contact_angle_given else 180.0
    return Scene(pieces=pieces, solids=solids, contact=(theta, theta), final_measure=_crowd_final,
                 notes=dict(leaf_normal=n, contact_angle=theta, drops_placed=len(pieces)))


def rain_on_glass(p, inp):
    rng = np.random.default_rng(inp.seed)
    t = math.radians(p["tilt_deg"])
    W, Hh, T = 12.0, 12.0, 1.0
    n = np.array([0.0, -math.sin(t), math.cos(t)])  # the plate's upper face normal (rotation about x)
    Vs, Fs = slab_mesh(-n * T / 2, (W, Hh, T), p["tilt_deg"])
    solids = _core.DropSolids()
    solids.add_mesh(Vs, Fs)
    h = p["edge_length"]

    def sample(rng):  # above the upper two thirds of the plate, 1.5-2.5 mm over it
        x = rng.uniform(-W / 2 + 1, W / 2 - 1)
        s_up = rng.uniform(-Hh / 6, Hh / 2 - 1)          # along the plate, up the slope
        point = np.array([x, s_up * math.cos(t), s_up * math.sin(t)])
        return point + n * rng.uniform(1.5, 2.5)

    r_range = (0.6 * inp.radius, inp.radius)
    first = _random_drops(rng, max(1, p["drops"] // 4), sample, r_range, h, (0, 0, 0))
    spawn = _spawn_hook(rng, every=10, per=4, sample=sample, r_range=r_range, h=h, velocity=(0, 0, 0),
                        limit=p["drops"] - len(first))
    z_min = -Hh / 2 * math.sin(t) - 3.0
    theta = inp.contact_angle if inp.contact_angle_given else 60.0
    contact = p["contact"] if inp.contact_angle_given else (40.0, 80.0)
    return Scene(pieces=first, solids=solids, contact=contact, hooks=[spawn, _removal_hook(z_min)],
                 final_measure=_crowd_final,
                 notes=dict(plate_mm=(W, Hh, T), tilt_deg=p["tilt_deg"], contact_angle=theta,
                            receding_advancing=contact))


def faucet(p, inp):
    """A falling jet in its own frame: gravity stretches a falling column, which the frame
    moving with its centre sees as an extensional velocity v_z = s z (s = stretch_rate);
    surface tension then breaks the thinning column up (Rayleigh–Plateau)."""
    rng = np.random.default_rng(inp.seed)
    rc = p["column_radius"]
    length = p["column_length"]
    V, F, vel = capsule_piece(rc, length, p["edge_length"], rng, 0.02)
    vel[:, 2] = p["stretch_rate"] * V[:, 2]
    wavelength = 9.01 * rc

    def final(sim, h, err, report):
        m = sim.mesh
        dv = m.drop_of_vertex
        cz = np.array([m.V[dv == d, 2].mean() for d in range(m.n_drops)])
        vols = np.asarray(m.volumes())
        big = vols > 0.2 * np.median(vols) if len(vols) else np.zeros(0, bool)
        z = np.sort(cz[big])
        gaps = np.diff(z)
        spacing = float(np.median(gaps)) if len(gaps) else None
        # each main drop's volume as a length of the starting column (π r² ℓ = V): the
        # wavelength it was cut from, independent of how far the stretching frame has
        # carried the drops apart since
        cut = vols[big] / (math.pi * rc ** 2) if big.any() else np.zeros(0)
        stats = lambda a: (float(np.mean(a)), float(np.std(a))) if len(a) else (None, None)
        (gm, gs), (lm, ls) = stats(gaps), stats(cut)
        err.update(final_drops=int(m.n_drops), main_drops=int(big.sum()), drop_spacing_median_mm=spacing,
                   drop_spacing_mean_mm=gm, drop_spacing_std_mm=gs, drop_gaps=int(len(gaps)),
                   drop_gaps_mm=gaps.tolist(), rayleigh_plateau_wavelength_mm=wavelength,
                   spacing_over_rayleigh_plateau=None if gm is None else gm / wavelength,
                   drop_column_length_mean_mm=lm, drop_column_length_std_mm=ls,
                   column_length_over_rayleigh_plateau=None if lm is None else lm / wavelength,
                   column_radius_mm=rc, drop_volumes_mm3=vols.tolist())
        if len(gaps):
            report.warn("faucet: the drop spacing is reported against Rayleigh–Plateau's 9.01 r but is not "
                        "expected to match it: the surface-only model's fastest-growing mode is the longest "
                        "(its growth rate² = (γ/dt)(1/r² − k²), see sim/bench/droplets.py rayleigh_plateau); "
                        "the 9.01 r maximum comes from the interior flow's inertia, which it does not have")

    return Scene(pieces=[(V, F, vel)], final_measure=final,
                 notes=dict(column_radius_mm=rc, column_length_mm=length, stretch_rate_1_s=p["stretch_rate"],
                            rayleigh_plateau_wavelength_mm=wavelength),
                 operators_off={"contact_angle": "no solid: the jet is followed in its own frame",
                                "solid_contact": "no solid: the jet is followed in its own frame"})


MODEL_SIZE_MAX_MM = 1000.0  # drop-on-model: a model larger than a metre is taken for a units mistake


def drop_on_model(p, inp):
    if not inp.model:
        raise InputError(None, "drop-on-model needs --model FILE")
    mold = load_mold(inp.model, units=inp.model_units, scale=inp.model_scale, work_area_mm=1e6, up=inp.model_up,
                     base_cut_setting=inp.model_base_cut)
    size = float(np.ptp(mold.vertices, axis=0).max())
    if size > MODEL_SIZE_MAX_MM:  # mm-sized drops on a model metres across: the file's units are not what was said
        raise InputError(inp.model, f"model is {size:.0f} mm across, larger than {MODEL_SIZE_MAX_MM:g} mm for mm-sized "
                                    f"drops (read as {inp.model_units}: wrong --units or --scale?)")
    solids = _core.DropSolids()
    solids.add_mesh(mold.vertices, mold.faces)
    lo, hi = mold.bounds
    rng = np.random.default_rng(inp.seed)
    h = p["edge_length"]
    span = hi - lo
    pieces = _random_drops(rng, p["drops"], _box_sampler(np.r_[lo[:2] + 0.2 * span[:2], hi[2] + 1.5 * inp.radius],
                                                         np.r_[hi[:2] - 0.2 * span[:2], hi[2] + 3.5 * inp.radius]),
                           (0.6 * inp.radius, inp.radius), h, (0, 0, 0))
    theta = inp.contact_angle if inp.contact_angle_given else 40.0
    contact = p["contact"] if inp.contact_angle_given else (40.0, 110.0)
    return Scene(pieces=pieces, solids=solids, contact=contact,
                 hooks=[_removal_hook(lo[2] - 3.0)], final_measure=_crowd_final,
                 notes=dict(model=str(inp.model), model_bounds_mm=mold.bounds.tolist(), contact_angle=theta))


BUILDERS = {
    "shrinking-sphere": shrinking_sphere, "sessile": sessile, "two-drops": two_drops,
    "hydrophilic-impact": hydrophilic_impact, "lotus-leaf": lotus_leaf, "rain-on-glass": rain_on_glass,
    "faucet": faucet, "drop-on-model": drop_on_model,
}
