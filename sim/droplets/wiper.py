"""The wiper of the rain-on-glass scene (thesis §2.5, Fig 2.17): "the user moves a wiper
over the glass with the mouse; it pushes the drops on its path aside".

The wiper is a blade solid of the core (`DropSolids.add_blade`: a rounded oriented box)
lying on the glass, its bottom sunk a little into the plate so that no drop slips under
it. `Wiper` is a DropSim hook (`sim.hooks.append(wiper)`): at the start of each step it
moves the blade towards where its time-stamped target is at the step's end time and
gives it the velocity v_s = Δcentre/dt (`DropSolids.move_blade`), so the contact
operator of eq 2.1 projects the drop vertices it touches out of it and carries them
with it; then it passes the blade's push on to the whole of each drop it touches
(`drop_blade_push`, not in the thesis, see core/drops/solids.h).

Tunnelling: a drop vertex deeper in the blade than its half-thickness would be projected
out of the far side, so the blade's step is bounded to `max_step` (half of its smallest
half-size, rounding included) and a fast target is chased over several steps; the
steps that were bounded are counted (`bounded()`, the report's `bounded`).

Targets are (time [s] of the simulation, centre [mm]) samples, followed piecewise
linearly and held after the last one: a scripted path, or the mouse (the live view
stamps each pick with the simulation time it arrives at). Units: mm, s.
"""
from __future__ import annotations

import math

import numpy as np

from fabsim import _core


class Wiper:
    """A user-driven blade on a solid plate, as a DropSim hook.

    solids: the scene's `_core.DropSolids` (the blade is added to it).
    plane_point, plane_normal: the plate's upper face [mm] (unit outward normal).
    along: the blade's length direction in the plate (projected onto it).
    center: where the blade starts, a point on the plate [mm] (it is lifted so its
        bottom sits `sink` below the plate surface).
    length, thickness, height: the blade's size [mm]; rounding [mm] of its edges.
    """

    def __init__(self, solids, plane_point, plane_normal, along, center, *, length=3.0, thickness=0.6,
                 height=1.6, rounding=0.1, sink=0.3, max_step=None):
        n = np.asarray(plane_normal, float)
        n = n / np.linalg.norm(n)
        u = np.asarray(along, float)
        u = u - (u @ n) * n
        if not np.linalg.norm(u) > 0:
            raise ValueError("wiper: `along` must not be normal to the plate")
        u /= np.linalg.norm(u)
        self.n, self.u, self.v = n, u, np.cross(n, u)
        self.plane_point = np.asarray(plane_point, float)
        self.half = np.array([length / 2, thickness / 2, height / 2]) - rounding
        if (self.half < 0).any() or rounding < 0 or sink < 0 or sink >= height:
            raise ValueError("wiper: need rounding <= every half-size and 0 <= sink < height")
        self.rounding = float(rounding)
        # centre height above the plate: its bottom face sits `sink` inside the plate
        self.lift = height / 2 - sink
        self.solids = solids
        axes = np.c_[u, self.v, n]
        self.k = solids.add_blade(self.to_center(center), axes, self.half, self.rounding)
        self.max_step = float(max_step) if max_step is not None else 0.5 * (self.half.min() + self.rounding)
        self.targets: list[tuple[float, np.ndarray]] = []
        self.steps = 0
        self.steps_bounded = 0
        self.drop_pushes = 0          # (drop, step) pairs pushed
        self.travel_mm = 0.0
        self.max_speed_mm_s = 0.0

    # ------------------------------------------------------------ placement
    def to_center(self, point) -> np.ndarray:
        """Blade centre for a point on (or above) the plate: projected onto it and lifted."""
        p = np.asarray(point, float)
        p = p - ((p - self.plane_point) @ self.n) * self.n
        return p + self.lift * self.n

    def set_target(self, point, t: float) -> None:
        """The blade should be over `point` (on the plate, mm) at simulation time t [s]."""
        c = self.to_center(point)
        if self.targets and t < self.targets[-1][0]:
            t = self.targets[-1][0]   # stamps never go back (a late event joins the last)
        self.targets.append((float(t), c))
        if len(self.targets) > 256:   # only the recent path matters to a live drag
            del self.targets[:-128]

    def target_at(self, t: float) -> np.ndarray | None:
        targets = list(self.targets)   # a copy: the UI thread may append meanwhile
        if not targets:
            return None
        ts = [s for s, _ in targets]
        j = int(np.searchsorted(ts, t, side="right"))
        if j == 0:
            return targets[0][1]
        if j >= len(ts):
            return targets[-1][1]
        (t0, c0), (t1, c1) = targets[j - 1], targets[j]
        w = (t - t0) / (t1 - t0) if t1 > t0 else 1.0
        return (1 - w) * c0 + w * c1

    @property
    def center(self) -> np.ndarray:
        return np.asarray(self.solids.blade(self.k)["center"])

    @property
    def velocity(self) -> np.ndarray:
        return np.asarray(self.solids.blade(self.k)["velocity"])

    def box(self):
        """(center, axes (3,3) columns, full size (3,) including rounding) for drawing."""
        b = self.solids.blade(self.k)
        return np.asarray(b["center"]), np.asarray(b["axes"]), 2 * (np.asarray(b["half_extents"]) + b["rounding"])

    # ------------------------------------------------------------ the hook
    def __call__(self, sim) -> None:
        goal = self.target_at(sim.t + sim.dt)
        if goal is None:
            goal = self.center
        before = self.center
        s = self.solids.move_blade(self.k, goal, sim.dt, self.max_step)
        self.steps += 1
        self.steps_bounded += s < 1.0
        step = float(np.linalg.norm(self.center - before))
        self.travel_mm += step
        self.max_speed_mm_s = max(self.max_speed_mm_s, step / sim.dt)
        if sim.mesh.n_vertices and sim.inertia:
            self.drop_pushes += int(sim._timed("wiper", _core.drop_blade_push, sim.mesh, self.solids, self.k,
                                                 sim.dt))

    def bounded(self) -> dict:
        """For the report's `bounded`: how the wiper was kept from tunnelling."""
        return dict(wiper_steps_bounded=int(self.steps_bounded), wiper_steps=int(self.steps),
                    wiper_max_step_mm=self.max_step,
                    wiper_bound="per-step motion bounded (the blade chases a fast target over several steps)")

    def stats(self) -> dict:
        return dict(self.bounded(), drop_pushes=int(self.drop_pushes), travel_mm=self.travel_mm,
                    max_speed_mm_s=self.max_speed_mm_s)


def rain_wiper(sim, tilt_deg: float, start=None, **kw) -> Wiper:
    """The wiper of `rain-on-glass` (plate's upper face through the origin, normal
    (0, -sin t, cos t)), its length up the slope, parked left of the 12 mm plate unless
    `start` (a point on the plate) is given; appended to sim.hooks (after the scene's
    spawning and removal, so it pushes the current mesh)."""
    t = math.radians(tilt_deg)
    n = np.array([0.0, -math.sin(t), math.cos(t)])
    up = np.array([0.0, math.cos(t), math.sin(t)])
    start = np.array([-8.0, 0.0, 0.0]) if start is None else np.asarray(start, float)
    w = Wiper(sim.solids, np.zeros(3), n, up, start, **kw)
    sim.hooks.append(w)
    return w


def plane_wiper(sim, along=(0.0, 1.0, 0.0), start=(0.0, 0.0, 0.0), **kw) -> Wiper:
    """A wiper on the plane z = 0 (sessile drops), appended to sim.hooks."""
    w = Wiper(sim.solids, np.zeros(3), (0.0, 0.0, 1.0), along, start, **kw)
    sim.hooks.append(w)
    return w
