"""Self-contact of the thermoforming sheet (not in the thesis, §4.7 leaves it
out): where the mold folds the sheet (between legs, under a belly, at a concave
foot) the two layers meet and rest on each other as a web instead of passing
through each other. The barrier, its continuous collision detection and the
motion check are in the core (core/sheet/sheet_self_contact.h); here: its scale
(d̂, κ) and the checks of the moves made outside Newton (the loading predictor
and the attachment onto the mold).

Units: mm, N, N/mm² (MPa).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fabsim import _core


@dataclass(frozen=True)
class SelfContactScale:
    dhat_mm: float         # activation distance d̂ of the barrier
    kappa_n_mm: float      # barrier stiffness κ
    rest_gap_mm: float     # smallest distance between non-incident primitives of the flat rest sheet


def self_contact_scale(rest_xy: np.ndarray, faces: np.ndarray, thickness_mm: float, pressure_mpa: float,
                       modulus_mpa: float, vertex_area_mm2: np.ndarray) -> SelfContactScale:
    """d̂ and κ of the barrier for a sheet of rest positions rest_xy (n,2) mm,
    faces (m,3), thickness h0 mm, vacuum pressure (N/mm²), Young's modulus
    (N/mm²) and rest vertex areas (n,) mm².

    d̂: two layers of a sheet touch when their mid-surfaces are h0 apart, so
    d̂ = h0, but never more than half the smallest distance between
    non-incident primitives of the flat rest sheet (about a triangle height):
    the barrier must not act at rest, and a triangle has to be crushed to half
    its height in its own plane before its neighbours push it apart.

    κ: under the vacuum pressure p a layer pushes on the layer below with
    about p A_v per vertex (A_v the mean rest vertex area). b'(d̂/2) =
    -1.19 κ d̂, so κ = p A_v / d̂ holds that force at about half of d̂: the
    layers of a web rest at a fraction of d̂, not pressed through it. Without
    vacuum (a loading-only run) the pressure scale is 1 % of the modulus."""
    x = np.zeros((len(rest_xy), 3))
    x[:, :2] = rest_xy
    gap, _ = _core.self_contact_min_distance(x, np.ascontiguousarray(faces, dtype=np.int32), float(thickness_mm))
    dhat = min(float(thickness_mm), 0.8 * float(gap)) if math.isfinite(gap) else float(thickness_mm)
    p = pressure_mpa if pressure_mpa > 0 else 0.01 * modulus_mpa
    kappa = p * float(np.mean(vertex_area_mm2)) / dhat
    return SelfContactScale(dhat_mm=dhat, kappa_n_mm=kappa, rest_gap_mm=float(gap))


@dataclass
class SelfContactStats:
    """What the self-contact did over a run (report.json's `self_contact`)."""

    dhat_mm: float
    kappa_n_mm: float
    max_active_pairs: int = 0          # most pairs within d̂ at a Newton iterate
    min_distance_mm: float = math.inf  # smallest pair distance at a Newton iterate
    ccd_capped_iterations: int = 0     # Newton iterations whose step the CCD shortened
    predictor_fallbacks: int = 0       # loading predictors dropped: they would have crossed a layer
    attachments_deferred: int = 0      # vertex attachments deferred: the projection would have crossed a layer
    candidate_searches: int = 0        # spatial searches for pairs (the Verlet list's rebuilds)
    time_search_s: float = 0.0         # in the candidate searches
    time_ccd_s: float = 0.0            # in selecting each step's pairs and capping it (CCD)
    time_barrier_s: float = 0.0        # in the barrier's energy, gradient and Hessian

    def add_newton(self, info: dict) -> None:
        self.max_active_pairs = max(self.max_active_pairs, int(info["self_contact_max_active"]))
        self.min_distance_mm = min(self.min_distance_mm, float(info["self_contact_min_distance"]))
        self.ccd_capped_iterations += int(info["self_contact_capped_steps"])
        self.candidate_searches += int(info["self_contact_searches"])
        self.time_search_s += float(info["time_self_contact_search_s"])
        self.time_ccd_s += float(info["time_self_contact_ccd_s"])
        self.time_barrier_s += float(info["time_self_contact_barrier_s"])

    def as_dict(self) -> dict:
        d = dict(self.__dict__)
        d["min_distance_mm"] = d["min_distance_mm"] if math.isfinite(d["min_distance_mm"]) else None
        return d


def safe_start(x_from: np.ndarray, candidates: list[np.ndarray], faces: np.ndarray, fixed: np.ndarray,
               dhat_mm: float) -> tuple[np.ndarray, int]:
    """The first of `candidates` (each (n,3) mm) that the sheet reaches from
    x_from (n,3) by a linear move without a layer crossing another (or coming
    deep into the barrier), and its index; the last candidate if none does
    (the Newton solve then rejects it and the step is halved)."""
    for k, x_to in enumerate(candidates):
        t, _ = _core.self_contact_motion_bound(x_from, x_to, faces, fixed, dhat_mm)
        if t >= 1.0:
            return x_to, k
    return candidates[-1], len(candidates) - 1


def safe_moves(x_from: np.ndarray, moved: np.ndarray, targets: np.ndarray, faces: np.ndarray, fixed: np.ndarray,
               dhat_mm: float, rounds: int = 4) -> np.ndarray:
    """(k,) bool: which of the vertices `moved` (k,) may go from x_from (n,3)
    to targets (k,3) mm at once without a layer crossing another. The vertices
    of a blocked pair are held back and the rest checked again (holding one
    back can expose a pair of two others), `rounds` times; then none move."""
    keep = np.ones(len(moved), bool)
    for k in range(rounds + 1):
        x_to = x_from.copy()
        x_to[moved[keep]] = targets[keep]
        t, blocked = _core.self_contact_motion_bound(x_from, x_to, faces, fixed, dhat_mm)
        if t >= 1.0:
            return keep
        if k < rounds:
            keep &= ~np.asarray(blocked)[moved]
    return np.zeros(len(moved), bool)
