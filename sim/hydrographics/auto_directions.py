"""Automatic choice of dipping directions for multi-immersion hydrographics
(thesis §3.5, which leaves the choice to the user and names automatic choice
as future work; issue 5 item 3).

`choose_directions(model_path, n, ...)` evaluates every candidate direction with
the fast Stokes stretch (`sim.dip_stretch.dip_stretch`: σ1 of eq 3.6 per model
triangle, NaN where the film never landed), then picks the n directions that
colour the surface with the least worst stretch, and the order of the dips.
The pure parts work on a (candidates x faces) stretch matrix and are tested on
synthetic matrices with a known optimum:

- `candidate_directions(count)`: the allowed directions (`allowed_directions`,
  the one place that says which directions the mount can dip in), spread
  evenly (a Fibonacci spiral) plus the axis-aligned ones a user would pick by
  hand;
- `rank_subsets(stretch, area, n)`: exact enumeration of all n-subsets;
- `dip_order(covered, regions, area)`: the order of the dips (least area of
  already coloured surface that later films land on again);
- `select(...)`, `auto_report(...)`: the chosen set with the best single dip
  and the hand choice beside it, and the report section;
- `directions_info(choice)`, `write_unreachable_map(...)`: what the
  multi-immersion pipeline (sim/hydrographics/multi_immersion.py) takes from the search.

Candidates whose dip cannot be simulated (the footprint does not fit the film,
the travel is too short) are left out and listed in the report's `skipped`.

The objective (README.md, "Automatic dipping directions"): each face
takes its best chosen direction (the thesis' segmentation, §3.5.1: least
stretch), best_S(f) = min_{i in S} σ1_i(f), +inf where no chosen dip lands.
A set's coverage is the area of the reachable faces it covers over the
reachable area (reachable = covered by at least one candidate), its worst
stretch the largest best_S(f) over the faces it covers. The search

  1. requires coverage >= min(coverage_target, best coverage any n-subset
     reaches) - coverage_slack, and at least the hand choice's coverage when
     it has n directions (coverage is a constraint: a set must not win by
     leaving the hard faces bare, nor cover less than the axis-aligned
     choice), and
  2. among those minimises the worst stretch, then (ties) maximises coverage,
     then minimises the area-weighted mean stretch.

All angles/directions: unit vectors in the model frame (after --units/--scale,
and with choose_directions' `frame` after --up and --rotate: the placed model),
pointing the way the object travels into the water. Areas in mm².
"""
from __future__ import annotations

import contextlib
import itertools
import math
import multiprocessing
import os
import time
from concurrent.futures import ProcessPoolExecutor, TimeoutError
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from fabsim.sim.base_cut import BASE_CUT_AUTO
from fabsim.sim.errors import Cancelled, InputError
from fabsim.sim import model_io
from fabsim.sim.hydrographics.dip_stretch import dip_stretch, FAST_SETTINGS, load_reference, SEARCH_SETTINGS
from fabsim.sim.hydrographics.inputs import parse_direction, UP_TOLERANCE
from fabsim.sim.hydrographics.atlas import write_atlas
from fabsim.sim.hydrographics.placement import check_normals

Progress = Callable[[float, str], None]

# defaults of the search (README.md, "Automatic dipping directions")
SPIRAL_COUNT = 24            # evenly spread candidates on the allowed hemisphere (+ the axis-aligned ones)
COVERAGE_TARGET = 1.0        # as much of the reachable surface as the best n-subset reaches ...
COVERAGE_SLACK = 0.002       # ... less this fraction of the reachable area (slivers only one odd dip reaches)
EXACT_LIMIT = 250_000        # subsets enumerated exactly; above it a greedy start + swap search
DUPLICATE_DEG = 5.0          # candidates closer than this are one candidate
REFINE_ROUNDS = 0            # local refinement rounds around the chosen directions (off: see README)
REFINE_DEG = 15.0            # first round's step: about half the spiral's spacing (~29° at 24 points)
HAND_TILT_DEG = 10.0         # the hand choice's ±x, ±y dips, tilted this far below the horizontal
AXES = {"-z": (0.0, 0.0, -1.0), "+x": (1.0, 0.0, 0.0), "-x": (-1.0, 0.0, 0.0),
        "+y": (0.0, 1.0, 0.0), "-y": (0.0, -1.0, 0.0), "+z": (0.0, 0.0, 1.0)}


# --------------------------------------------------------------------------- candidates

def allowed_directions(d: np.ndarray) -> np.ndarray:
    """Which directions (k,3) (model frame) the mount can dip the object in:
    the rule of sim/hydrographics/dip_stretch.py (the mount holds the model from its +z
    side, so the travel must have d_z < 0: no sideways or upward dips).
    The one place the search asks; returns (k,) bool."""
    d = np.atleast_2d(np.asarray(d, dtype=np.float64))
    norm = np.linalg.norm(d, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.isfinite(norm) & (norm > 1e-12) & (d[:, 2] / norm < -UP_TOLERANCE)


def hand_directions(tilt_deg: float = HAND_TILT_DEG) -> dict[str, np.ndarray]:
    """The axis-aligned directions a user would choose by hand, as the mount
    allows them: -z, and ±x, ±y tilted `tilt_deg` below the horizontal (a
    sideways dip is not allowed). name -> unit vector."""
    t = math.radians(tilt_deg)
    out = {}
    for name, v in AXES.items():
        a = np.array(v)
        if a[2] == 0.0:
            a = np.r_[math.cos(t) * a[:2], -math.sin(t)]
        if allowed_directions(a)[0]:
            out[name] = a
    return out


def fibonacci_directions(count: int) -> np.ndarray:
    """`count` nearly evenly spread unit vectors over the lower hemisphere
    z in [-1, 0) (a Fibonacci spiral: equal-area bands, golden-angle turns)."""
    k = np.arange(count) + 0.5
    z = -1.0 + k / count          # equal area: uniform in z
    phi = k * math.pi * (3.0 - math.sqrt(5.0))
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    return np.c_[r * np.cos(phi), r * np.sin(phi), z]


def candidate_directions(count: int = SPIRAL_COUNT) -> tuple[np.ndarray, list[str]]:
    """The candidate set: the allowed axis-aligned directions first (so the
    hand choice is among them and evaluated by the same runs), then a
    `count`-point spiral over the lower hemisphere, without near-duplicates
    (< DUPLICATE_DEG apart). Returns (C,3) unit vectors and C labels."""
    dirs, labels = [], []
    for name, v in hand_directions().items():
        dirs.append(v)
        labels.append(name)
    spiral = fibonacci_directions(int(count))
    spiral = spiral[allowed_directions(spiral)]
    cos_dup = math.cos(math.radians(DUPLICATE_DEG))
    for i, v in enumerate(spiral):
        if dirs and np.max(np.asarray(dirs) @ v) > cos_dup:
            continue
        dirs.append(v / np.linalg.norm(v))
        labels.append(f"s{i}")
    return np.asarray(dirs), labels


def direction_label(d: np.ndarray) -> str:
    """'(dx, dy, dz)' to 3 decimals."""
    return "(" + ", ".join(f"{v:+.3f}" for v in d) + ")"


# --------------------------------------------------------------------------- the objective

def _as_inf(stretch: np.ndarray, covered: np.ndarray | None = None) -> np.ndarray:
    """Stretch matrix with +inf wherever the film never landed."""
    s = np.array(stretch, dtype=np.float64)
    bad = ~np.isfinite(s)
    if covered is not None:
        bad |= ~np.asarray(covered, dtype=bool)
    s[bad] = np.inf
    return s


def area_quantile(values: np.ndarray, area: np.ndarray, q: float) -> float:
    """Area-weighted q-quantile (q in [0,1]) of per-face values (finite ones)."""
    ok = np.isfinite(values) & (area > 0)
    if not ok.any():
        return float("nan")
    v, a = values[ok], area[ok]
    o = np.argsort(v)
    c = np.cumsum(a[o])
    i = int(np.searchsorted(c, q * c[-1] - 1e-12 * c[-1]))
    return float(v[o][min(i, len(v) - 1)])


@dataclass
class SubsetScores:
    """Per subset (K of them): its coverage, worst and mean stretch."""

    subsets: np.ndarray      # (K,n) candidate indices
    coverage: np.ndarray     # (K,) covered reachable area / reachable area
    worst: np.ndarray        # (K,) largest best-stretch over the faces it covers (inf: covers nothing)
    mean: np.ndarray         # (K,) area-weighted mean best-stretch over those faces


def score_subsets(s_inf: np.ndarray, area: np.ndarray, reachable: np.ndarray, subsets: np.ndarray,
                  chunk_cells: int = 2_000_000) -> SubsetScores:
    """Scores of the subsets (K,n) of rows of s_inf (C,F) (+inf: not covered);
    area (F,) face areas, zero for faces outside the segmented surface;
    reachable (F,) bool."""
    subsets = np.asarray(subsets, dtype=np.int64).reshape(len(subsets), -1)
    K = len(subsets)
    # only reachable surface faces can change a score; float32 halves the memory traffic
    # (σ1 to 7 digits is far finer than the fast run's own error)
    cols = np.asarray(reachable, dtype=bool) & (np.asarray(area) > 0)
    s = np.ascontiguousarray(s_inf[:, cols], dtype=np.float32)
    a = np.asarray(area, dtype=np.float64)[cols].astype(np.float32)
    total = float(np.asarray(area, dtype=np.float64)[np.asarray(reachable, dtype=bool)].sum())
    F = s.shape[1]
    cov, worst, mean = np.zeros(K), np.full(K, np.inf), np.full(K, np.nan)
    step = max(1, chunk_cells // max(F, 1))
    for k0 in range(0, K, step):
        sub = subsets[k0:k0 + step]
        best = s[sub[:, 0]]
        for j in range(1, sub.shape[1]):
            np.minimum(best, s[sub[:, j]], out=best)
        fin = np.isfinite(best)
        # σ1 > 0, so the faces no chosen dip covers can be zeroed: max and sums skip them
        clipped = np.where(fin, best, np.float32(0.0))
        ca = fin.astype(np.float32) @ a
        sl = slice(k0, k0 + len(sub))
        cov[sl] = ca / total if total > 0 else 0.0
        w = clipped.max(axis=1) if F else np.zeros(len(sub))
        worst[sl] = np.where(ca > 0, w, np.inf)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean[sl] = np.where(ca > 0, (clipped @ a) / ca, np.nan)
    return SubsetScores(subsets=subsets, coverage=cov, worst=worst, mean=mean)


def _all_subsets(C: int, n: int) -> np.ndarray:
    return np.fromiter(itertools.chain.from_iterable(itertools.combinations(range(C), n)), dtype=np.int64,
                       count=math.comb(C, n) * n).reshape(-1, n)


def _key(sc: SubsetScores, k: int, c_req: float) -> tuple:
    """The objective as a sortable tuple: feasible first, least worst, most coverage, least mean."""
    return (not sc.coverage[k] >= c_req - 1e-12, sc.worst[k], -sc.coverage[k],
            sc.mean[k] if np.isfinite(sc.mean[k]) else np.inf)


def _greedy_coverage(s_inf, area, reachable, n) -> float:
    """Coverage of the greedy max-coverage n-set (the standard (1-1/e) set-cover
    greedy): the coverage requirement of the local search."""
    fin = np.isfinite(s_inf) & reachable
    got = np.zeros(s_inf.shape[1], dtype=bool)
    for _ in range(n):
        gain = (fin & ~got) @ area
        got |= fin[int(np.argmax(gain))]
    tot = float(area[reachable].sum())
    return float(area[got].sum() / tot) if tot > 0 else 0.0


def _swap_search(s_inf, area, reachable, n, c_req) -> list[int]:
    """Large sets only (more than EXACT_LIMIT subsets): greedy start, then
    single swaps while the objective improves. A local optimum, said so in the report."""
    C = s_inf.shape[0]
    chosen: list[int] = []
    for _ in range(n):
        trial = [chosen + [c] for c in range(C) if c not in chosen]
        sc = score_subsets(s_inf, area, reachable, np.array(trial))
        chosen = trial[min(range(len(trial)), key=lambda k: _key(sc, k, c_req))]
    base = _key(score_subsets(s_inf, area, reachable, np.array([chosen])), 0, c_req)
    improved = True
    while improved:
        improved = False
        trial = [chosen[:j] + [c] + chosen[j + 1:] for j in range(n) for c in range(C) if c not in chosen]
        sc = score_subsets(s_inf, area, reachable, np.array(trial))
        k = min(range(len(trial)), key=lambda k: _key(sc, k, c_req))
        if _key(sc, k, c_req) < base:
            chosen, base, improved = trial[k], _key(sc, k, c_req), True
    return sorted(chosen)


@dataclass
class Ranking:
    """Subsets of one size ranked by the objective, best first."""

    scores: SubsetScores      # all scored subsets (exact: every n-subset)
    order: np.ndarray         # indices into scores, best first (feasible ones first)
    feasible: np.ndarray      # (K,) bool: meets the coverage requirement
    coverage_required: float
    coverage_best: float      # best coverage of any n-subset
    exact: bool

    @property
    def best(self) -> np.ndarray:
        return self.scores.subsets[self.order[0]]

    def row(self, rank: int) -> dict:
        k = self.order[rank]
        return {"subset": self.scores.subsets[k].tolist(), "coverage": float(self.scores.coverage[k]),
                "worst_stretch": float(self.scores.worst[k]), "mean_stretch": float(self.scores.mean[k]),
                "meets_coverage": bool(self.feasible[k])}


def _ranking_keys(sc: SubsetScores, c_req: float):
    """(order, feasible): the subsets sorted feasible first, then by worst
    stretch, then by -coverage, then by mean stretch (the `_key` tuple, vectorised)."""
    feas = sc.coverage >= c_req - 1e-12
    order = np.lexsort((np.nan_to_num(sc.mean, nan=np.inf), -sc.coverage, sc.worst, ~feas))
    return order, feas


def rank_subsets(stretch: np.ndarray, area: np.ndarray, n: int, *, covered: np.ndarray | None = None,
                 reachable: np.ndarray | None = None, allowed_rows: np.ndarray | None = None,
                 coverage_target: float = COVERAGE_TARGET, coverage_slack: float = COVERAGE_SLACK,
                 coverage_floor: float = 0.0, exact_limit: int = EXACT_LIMIT) -> Ranking:
    """Rank the n-subsets of the candidates by the objective (module doc).

    stretch (C,F) σ1 per candidate and face (NaN/inf: not covered; or give
    `covered` (C,F) bool); area (F,) mm², 0 for faces that are not part of the
    segmented surface (capped bases); reachable (F,) bool, default: covered by
    some candidate; allowed_rows: only subsets of these candidates (the hand
    choice); coverage_floor: the requirement is at least this (the hand
    choice's coverage). Exact enumeration when C(rows, n) <= exact_limit.
    """
    s_inf = _as_inf(stretch, covered)
    area = np.asarray(area, dtype=np.float64)
    if reachable is None:
        reachable = np.isfinite(s_inf).any(axis=0)
    rows = np.arange(s_inf.shape[0]) if allowed_rows is None else np.asarray(allowed_rows, dtype=np.int64)
    n = int(n)
    if not 1 <= n <= len(rows):
        raise InputError(None, f"cannot choose {n} directions out of {len(rows)} candidates")
    exact = math.comb(len(rows), n) <= exact_limit
    if exact:
        subsets = rows[_all_subsets(len(rows), n)]
        sc = score_subsets(s_inf, area, reachable, subsets)
        c_best = float(sc.coverage.max())
        c_req = max(0.0, min(coverage_target, c_best) - coverage_slack, min(coverage_floor, c_best))
    else:  # local search; its coverage requirement comes from the greedy max-coverage set
        c_best = _greedy_coverage(s_inf[rows], area, reachable, n)
        c_req = max(0.0, min(coverage_target, c_best) - coverage_slack, min(coverage_floor, c_best))
        sub = rows[_swap_search(s_inf[rows], area, reachable, n, c_req)]
        sc = score_subsets(s_inf, area, reachable, sub[None, :])
    order, feas = _ranking_keys(sc, c_req)
    return Ranking(scores=sc, order=order, feasible=feas, coverage_required=c_req, coverage_best=c_best,
                   exact=exact)


def subset_stats(stretch: np.ndarray, area: np.ndarray, reachable: np.ndarray, subset, covered=None) -> dict:
    """Coverage, worst, p99, p95, mean stretch of one subset, and its segmentation
    (per face the chosen direction's position in `subset`, -1 where none lands)."""
    s_inf = _as_inf(stretch, covered)[list(subset)]
    best = s_inf.min(axis=0)
    region = np.where(np.isfinite(best), np.argmin(s_inf, axis=0), -1)
    fin = np.isfinite(best) & (area > 0)
    a_r = np.where(reachable, area, 0.0)
    tot = float(a_r.sum())
    vals = np.where(fin, best, np.nan)
    return {"coverage": float(a_r[fin].sum() / tot) if tot > 0 else 0.0,
            "worst_stretch": float(np.max(best[fin])) if fin.any() else None,
            "p99_stretch": area_quantile(vals, area, 0.99), "p95_stretch": area_quantile(vals, area, 0.95),
            "mean_stretch": float(np.sum(best[fin] * area[fin]) / np.sum(area[fin])) if fin.any() else None,
            "region_area_fraction": [float(area[region == i].sum() / max(area[fin].sum(), 1e-300))
                                     for i in range(len(subset))],
            "_region": region}


# --------------------------------------------------------------------------- dip order

def dip_order(covered: np.ndarray, region: np.ndarray, area: np.ndarray) -> tuple[list[int], dict]:
    """The order of the dips of a chosen set.

    covered (n,F) bool: where each chosen dip's film lands; region (F,) the
    direction each face is coloured by (position in the set, -1: none); area (F,).
    The thesis dries the object between dips (§3.5.2), but every later film
    still lands, wet and activated, on whatever of the earlier regions it
    covers (the transparent, unprinted part of the film included), which can
    soften or lift the ink already there. So the order minimises the area of
    already-coloured surface that later films land on,
        rewet(π) = Σ_{k} Σ_{j<k} area(covered_{π_k} ∩ region_{π_j}),
    exactly over all n! orders (n <= 7; greedy beyond); ties: larger regions first
    (the largest area gets the first, cleanest dip). Returns (order, info)."""
    n = covered.shape[0]
    # M[i, j] = area of region j under dip i's film (i != j): the cost of dipping i after j
    M = np.zeros((n, n))
    reg_area = np.array([float(area[region == j].sum()) for j in range(n)])
    for i in range(n):
        for j in range(n):
            if i != j:
                M[i, j] = float(area[covered[i] & (region == j)].sum())

    def cost(p):
        return sum(M[p[k], p[j]] for k in range(len(p)) for j in range(k))

    if n <= 7:
        perms = list(itertools.permutations(range(n)))
        costs = np.array([cost(p) for p in perms])
        tie = np.array([-sum(reg_area[p[k]] * (n - k) for k in range(n)) for p in perms])
        o = np.lexsort((tie, np.round(costs, 9)))
        best = list(perms[o[0]])
        worst_cost = float(costs.max())
    else:  # greedy: next the dip whose film lands least on what is already coloured
        best, rest = [], list(range(n))
        while rest:
            c = min(rest, key=lambda i: (sum(M[i, j] for j in best), -reg_area[i]))
            best.append(c)
            rest.remove(c)
        worst_cost = None
    total = float(reg_area.sum())
    info = {"rule": "minimise the coloured area that later dips' films land on again (the thesis dries between "
                    "dips, §3.5.2, but a later film still wets the earlier regions it covers); ties: larger region "
                    "first",
            "rewet_area_mm2": cost(best), "rewet_fraction": cost(best) / total if total > 0 else 0.0,
            "rewet_area_worst_order_mm2": worst_cost,
            "film_on_other_regions_mm2": M.tolist(), "region_area_mm2": reg_area.tolist()}
    return [int(i) for i in best], info


# --------------------------------------------------------------------------- the search on the model

@dataclass
class AutoChoice:
    """What `choose_directions` found. Directions in dip order."""

    directions: np.ndarray          # (n,3) unit, model frame, in dip order
    candidate_indices: list         # (n,) the chosen candidates, in dip order
    candidates: np.ndarray          # (C,3)
    labels: list                    # (C,) '+x', 's3', ...
    stretch: np.ndarray             # (C,F) σ1 per candidate and model face, NaN where not covered
    covered: np.ndarray             # (C,F) bool
    face_area: np.ndarray           # (F,) mm² (0 on capped faces)
    reachable: np.ndarray           # (F,) bool: some candidate covers it
    unreachable: np.ndarray         # (F,) bool: surface no candidate reaches (the map)
    uncovered: np.ndarray           # (F,) bool: reachable but not covered by the chosen set
    region: np.ndarray              # (F,) position in `directions` of the dip colouring each face, -1: none
    dips: list                      # (n,) DipStretch of the chosen directions, dip order (reuse, no rerun)
    report: dict = field(default_factory=dict)


def printable_face_areas(model_path, units, scale, base_cut: str = BASE_CUT_AUTO) -> tuple:
    """Face areas (mm²) of the model as dip_stretch indexes it (base_cut: HydrographInputs');
    0 on capped faces (never printed)."""
    mold = load_reference(model_path, units, scale, base_cut)
    area = model_io.face_areas(mold.vertices, mold.faces)
    return np.where(mold.capped_faces, 0.0, area), mold


def check_n(n, n_candidates: int | None = None) -> int:
    """N of --auto-directions: a positive integer, at most the candidate count."""
    if isinstance(n, bool) or not (isinstance(n, (int, np.integer)) or (isinstance(n, str) and n.strip().isdigit())):
        try:
            f = float(n)
        except (TypeError, ValueError):
            raise InputError(None, f"--auto-directions needs a whole number of dips (got '{n}')") from None
        if not (math.isfinite(f) and f == int(f)):
            raise InputError(None, f"--auto-directions needs a whole number of dips (got '{n}')")
        n = int(f)
    n = int(n)
    if n < 1:
        raise InputError(None, f"--auto-directions {n}: at least one dip is needed")
    if n_candidates is not None and n > n_candidates:
        raise InputError(None, f"--auto-directions {n}: more dips than the {n_candidates} candidate directions")
    return n


def _tangent_neighbours(d: np.ndarray, delta_deg: float) -> np.ndarray:
    """The 4 directions delta_deg away from unit d, along two orthogonal tangents."""
    e1 = np.cross(d, [0.0, 0.0, 1.0])
    if np.linalg.norm(e1) < 1e-9:
        e1 = np.array([1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d, e1)
    t = math.radians(delta_deg)
    return np.array([math.cos(t) * d + math.sin(t) * s * e for e in (e1, e2) for s in (1.0, -1.0)])


def refine_candidates(chosen: np.ndarray, existing: np.ndarray, delta_deg: float) -> np.ndarray:
    """New directions to try around the chosen ones (k,3): each one's 4 tangent
    neighbours delta_deg away, those the mount allows and that are not within
    delta_deg/2 of a direction already evaluated."""
    out: list[np.ndarray] = []
    cos_dup = math.cos(math.radians(0.5 * delta_deg))
    for d in chosen:
        for v in _tangent_neighbours(np.asarray(d, dtype=np.float64), delta_deg):
            v = v / np.linalg.norm(v)
            if not allowed_directions(v)[0]:
                continue
            pool = np.vstack([existing] + out) if out else existing
            if np.max(pool @ v) > cos_dup:
                continue
            out.append(v[None, :])
    return np.vstack(out) if out else np.zeros((0, 3))


def _dip_worker(model_path, d, units, scale, threads, overrides):
    """One candidate's fast run in a worker process (the report's per-step list dropped: not
    needed here); the error line instead when this direction cannot be dipped."""
    try:
        ds = dip_stretch(model_path, d, units=units, scale=scale, fast=True, threads=threads, **overrides)
    except InputError as exc:   # (InputError does not survive pickling: its one line does)
        return exc.one_line()
    ds.report = {k: v for k, v in ds.report.items() if k != "steps"}
    return ds


def _resolve_workers(workers, threads) -> int:
    """Processes for the candidate runs: `workers` (None: 1, this process). A fast
    run is half Python (slicing, Triangle, landing), so on idle cores two
    processes with one native thread each can beat one with two; on this
    2-core machine under load (~7) both took 60 s for 29 runs, so the default
    stays 1 (no process start-up, live progress inside each run)."""
    if workers is None:
        return 1
    if not (isinstance(workers, (int, np.integer)) and workers >= 1):
        raise InputError(None, f"workers must be a whole number >= 1 (got {workers})")
    return int(workers)


def _candidate_set(candidates, hand: dict) -> tuple[np.ndarray, list, list]:
    """The candidates to evaluate: a spiral of `candidates` points (None: SPIRAL_COUNT)
    with the hand choice, or the given (C,3) directions plus the hand choice's missing
    ones. Returns ((C,3) unit directions, labels, sources 'axis' | 'spiral' | 'given')."""
    if candidates is None or isinstance(candidates, (int, np.integer)):
        if candidates is not None and int(candidates) < 0:
            raise InputError(None, f"the candidate count must be >= 0 (got {candidates})")
        cand, labels = candidate_directions(SPIRAL_COUNT if candidates is None else int(candidates))
    else:
        raw = np.asarray(candidates, dtype=np.float64)
        if raw.ndim != 2 or raw.shape[1] != 3:
            raise InputError(None, f"candidate directions must be a (k, 3) array (got shape {raw.shape})")
        cand = np.array([parse_direction(c) for c in raw])   # zero, non-finite, upward: its one-line error
        labels = [direction_label(d) for d in cand]
        for i, d in enumerate(cand):
            for name, v in hand.items():
                if np.dot(d, v) > 1 - 1e-9:
                    labels[i] = name
        for name, v in hand.items():   # the hand choice is always evaluated, for the comparison
            if name not in labels:
                cand = np.vstack([cand, v])
                labels.append(name)
    sources = ["axis" if lab in hand else ("spiral" if lab.startswith("s") else "given") for lab in labels]
    return cand, labels, sources


class _CandidateRuns:
    """The fast dips of the directions evaluated so far: per direction that could
    be dipped a row of σ1 and coverage over the model's F faces; the others (the
    footprint does not fit the film, the travel is too short, an open base) are
    left out and listed in `skipped` with their reason, the others still count."""

    def __init__(self, model_path, units, scale, n_faces: int, dip_overrides: dict, threads, per_worker, pool,
                 progress: Progress, cancel, budget: int, frame: np.ndarray | None = None):
        self.model_path, self.units, self.scale, self.F = model_path, units, scale, n_faces
        # directions come in the placed model's frame; each dip turns the file's own
        self.frame = np.eye(3) if frame is None else np.asarray(frame, dtype=np.float64)
        self.mount_up = np.array([0.0, 0.0, 1.0]) @ self.frame
        self.dip_overrides, self.threads, self.per_worker, self.pool = dip_overrides, threads, per_worker, pool
        self.progress, self.cancel, self.budget = progress, cancel, budget
        self.rows_S: list[np.ndarray] = []
        self.rows_cov: list[np.ndarray] = []
        self.dips: list = []
        self.runtimes: list[float] = []
        self.skipped: list[dict] = []

    def add(self, ds) -> None:
        fs = np.asarray(ds.face_stretch, dtype=np.float64)
        if fs.shape != (self.F,):
            raise RuntimeError(f"dip_stretch returned {fs.shape} face values for a model with {self.F} faces")
        self.rows_S.append(fs)
        self.rows_cov.append(np.asarray(ds.face_covered, dtype=bool) & np.isfinite(fs))
        self.dips.append(ds)
        self.runtimes.append(float(ds.runtime_s))

    def skip(self, d, lab: str, reason: str) -> None:
        self.skipped.append({"label": lab, "direction": [float(v) for v in d], "reason": reason})

    def matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """(C,F) σ1 and coverage of the kept directions, in evaluation order."""
        return np.vstack(self.rows_S), np.vstack(self.rows_cov)

    def evaluate(self, dirs, labs) -> list[bool]:
        """Dip each direction; returns which ones gave a result (the rest are in `skipped`)."""
        if self.pool is not None and len(dirs) > 1:
            return self._evaluate_in_pool(dirs, labs)
        kept = []
        for d, lab in zip(dirs, labs):
            if self.cancel and self.cancel():
                raise Cancelled("cancelled")
            i = len(self.dips) + len(self.skipped)

            def prog(f, m, i=i, lab=lab):
                self.progress(0.95 * min(1.0, (i + min(max(f, 0.0), 1.0)) / self.budget),
                              f"direction {i + 1} ({lab}): {m}")

            try:
                ds = dip_stretch(self.model_path, np.asarray(d) @ self.frame, units=self.units, scale=self.scale,
                                 fast=True, threads=self.threads, progress=prog, cancel=self.cancel,
                                 mount_up=self.mount_up, **self.dip_overrides)
            except InputError as exc:
                self.skip(d, lab, exc.one_line())
                kept.append(False)
                continue
            self.add(ds)
            kept.append(True)
        return kept

    def _evaluate_in_pool(self, dirs, labs) -> list[bool]:
        kept = []
        futures = [self.pool.submit(_dip_worker, self.model_path, np.asarray(d) @ self.frame, self.units, self.scale,
                                    self.per_worker, {**self.dip_overrides, "mount_up": self.mount_up})
                   for d in dirs]
        try:
            for fut, d, lab in zip(futures, dirs, labs):   # in order: rows follow the candidates
                while True:
                    try:
                        ds = fut.result(timeout=0.2)
                        break
                    except TimeoutError:
                        if self.cancel and self.cancel():
                            raise Cancelled("cancelled") from None
                if isinstance(ds, str):
                    self.skip(d, lab, ds)
                    kept.append(False)
                    continue
                self.add(ds)
                kept.append(True)
                self.progress(0.95 * min(1.0, (len(self.dips) + len(self.skipped)) / self.budget),
                              f"direction {len(self.dips)} ({lab}) done in {ds.runtime_s:.1f} s")
        except BaseException:
            for f in futures:
                f.cancel()
            raise
        return kept


def _worker_pool(workers: int):
    """A spawned process pool for workers > 1, else None (this process)."""
    if workers <= 1:
        return None
    # spawn, not fork: the parent's OpenMP thread pool does not survive a fork
    return ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))


@dataclass
class _Search:
    """The candidates after evaluation and the search over them."""

    cand: np.ndarray        # (C,3) the evaluated directions that could be dipped
    labels: list
    sources: list
    S: np.ndarray           # (C,F) σ1
    cov: np.ndarray         # (C,F) bool
    choice: dict            # select(...)'s result
    t_search: float = 0.0   # s in select
    t_refine: float = 0.0   # s in the refinement rounds' runs
    rounds: list = field(default_factory=list)


def _search_once(runs: _CandidateRuns, labels: list, hand: dict, area, n, coverage_target, coverage_slack,
                 runner_ups) -> tuple[np.ndarray, np.ndarray, dict, float]:
    """select() over everything evaluated: (S, cov, choice, seconds)."""
    S, cov = runs.matrices()
    t = time.perf_counter()
    ch = select(S, cov, area, n, coverage_target=coverage_target, coverage_slack=coverage_slack,
                hand_rows=[i for i, lab in enumerate(labels) if lab in hand], runner_ups=runner_ups)
    return S, cov, ch, time.perf_counter() - t


def _refine(runs: _CandidateRuns, sr: _Search, refine: int, search) -> None:
    """`refine` rounds: the 4 tangent neighbours of each chosen direction (REFINE_DEG
    away, halved every round) evaluated and the search repeated over everything."""
    delta = REFINE_DEG
    for r in range(refine):
        t = time.perf_counter()
        before = sr.choice["stats"]
        new = refine_candidates(sr.cand[sr.choice["subset"]], sr.cand, delta)
        labs = [f"r{r + 1}.{k}" for k in range(len(new))]
        kept = runs.evaluate(new, labs)
        new = new[np.asarray(kept, dtype=bool)] if len(new) else new
        labs = [lab for lab, k in zip(labs, kept) if k]
        sr.cand = np.vstack([sr.cand, new]) if len(new) else sr.cand
        sr.labels += labs
        sr.sources += [f"refinement round {r + 1}"] * len(new)
        sr.S, sr.cov, sr.choice, dt = search(sr.labels)
        sr.t_search += dt
        sr.t_refine += time.perf_counter() - t - dt
        after = sr.choice["stats"]
        sr.rounds.append({"round": r + 1, "delta_deg": delta, "directions_added": len(new),
                          "worst_stretch_before": before["worst_stretch"],
                          "worst_stretch_after": after["worst_stretch"],
                          "coverage_before": before["coverage"], "coverage_after": after["coverage"],
                          "mean_stretch_before": before["mean_stretch"], "mean_stretch_after": after["mean_stretch"],
                          "chosen_after": [sr.labels[i] for i in sr.choice["subset"]],
                          "time_s": time.perf_counter() - t})
        delta *= 0.5
        if not len(new):
            break


def _choice_report(sr: _Search, runs: _CandidateRuns, area, n: int, t_eval: float, t_all: float, threads,
                   workers: int, settings: str, dip_overrides: dict) -> dict:
    """The `auto_directions` report section of a finished search."""
    rep = auto_report(sr.cand, sr.labels, sr.S, sr.cov, area, sr.choice, runs.runtimes, runs.dips)
    for c, src in zip(rep["candidates"], sr.sources):
        c["source"] = src
    rep["refinement"] = {"rounds": sr.rounds, "first_delta_deg": REFINE_DEG,
                         "rule": "each round evaluates the 4 tangent neighbours of each chosen direction (delta "
                                 "degrees away, halved every round) and repeats the exact search over everything "
                                 "evaluated"}
    rep["n"] = n
    rep["timings_s"] = {"evaluate_candidates": t_eval, "refinement_runs": sr.t_refine, "search": sr.t_search,
                        "total": time.perf_counter() - t_all}
    rep["runs"] = len(runs.dips)
    rep["skipped"] = runs.skipped
    if runs.skipped:
        rep["why"] += (f"; {len(runs.skipped)} candidate direction{'s' if len(runs.skipped) > 1 else ''} could not "
                       f"be dipped and were left out (skipped: e.g. {runs.skipped[0]['reason']})")
    rep["threads"] = threads
    rep["workers"] = workers
    rep["dip_settings"] = {"name": settings, **FAST_SETTINGS, **dip_overrides}
    return rep


def _in_dip_order(sr: _Search, runs: _CandidateRuns, area, rep: dict) -> AutoChoice:
    """The AutoChoice with the chosen directions, their dips and the face regions in dip order."""
    choice = sr.choice
    order = choice["order"]
    chosen = [choice["subset"][k] for k in order]
    region_pos = choice["region"]          # position in the (unordered) subset
    remap = np.full(len(order) + 1, -1)
    for new_pos, old in enumerate(order):
        remap[old] = new_pos
    region = np.where(region_pos >= 0, remap[region_pos], -1)
    return AutoChoice(directions=sr.cand[chosen], candidate_indices=chosen, candidates=sr.cand, labels=sr.labels,
                      stretch=sr.S, covered=sr.cov, face_area=area, reachable=choice["reachable"],
                      unreachable=choice["unreachable"], uncovered=choice["uncovered"], region=region,
                      dips=[runs.dips[c] for c in chosen], report=rep)


def choose_directions(model_path, n, *, candidates: np.ndarray | int | None = None, units: str = "mm",
                      scale: float = 1.0, threads: int | None = None, progress: Progress | None = None,
                      cancel: Callable[[], bool] | None = None, refine: int = REFINE_ROUNDS,
                      coverage_target: float = COVERAGE_TARGET, coverage_slack: float = COVERAGE_SLACK,
                      runner_ups: int = 5, workers: int | None = None, settings: str = "search",
                      frame: np.ndarray | None = None, **dip_overrides) -> AutoChoice:
    """Choose n dipping directions (and their order) for the model.

    model_path, units, scale: the model as for `fabsim hydrograph`.
    candidates: (C,3) directions (model frame; each must be allowed: d_z < 0),
    or an int = the spiral's count (default SPIRAL_COUNT), or None. The hand
    choice's directions are always evaluated too. Every candidate is one fast
    Stokes run (`dip_stretch(..., fast=True)`), at settings = "search"
    (dip_stretch.SEARCH_SETTINGS: 25 dpi, 1.5 mm; ~0.5 s a dip on the cow) or
    "fast" (its FAST_SETTINGS, which the pipeline's segmentation uses: 50 dpi,
    1 mm, 1-2 s); dip_overrides (any HydrographInputs field) go on top.
    refine: rounds of local refinement: the 4 tangent neighbours of each
    chosen direction, REFINE_DEG away (halved each round), are evaluated and
    the exact search repeated over everything evaluated.
    workers: processes for the candidate runs (None = 1: in this process, with
    live progress inside each run; > 1: a spawned process pool, which like any
    multiprocessing needs a script's top level under `if __name__ == "__main__"`).
    frame: (3,3) the file's frame to the placed model's (MultiImmersionInputs.to_placed():
    --up, then --rotate); the candidates and the chosen directions are then relative to
    the placed model, each dip turns the file's own (None: the file's frame).
    Raises InputError for a bad n or a candidate the mount cannot dip in.
    """
    progress = progress or (lambda f, m: None)
    t_all = time.perf_counter()
    if settings not in ("search", "fast"):
        raise InputError(None, f"settings must be 'search' or 'fast' (got '{settings}')")
    dip_overrides = {**(SEARCH_SETTINGS if settings == "search" else {}), **dip_overrides}
    hand = hand_directions()
    cand, labels, sources = _candidate_set(candidates, hand)
    n = check_n(n, len(cand))
    if not (isinstance(refine, (int, np.integer)) and refine >= 0):
        raise InputError(None, f"refine must be a whole number of rounds >= 0 (got {refine})")
    area, _ = printable_face_areas(model_path, units, scale, dip_overrides.get("base_cut", BASE_CUT_AUTO))
    check_normals(model_path, units, scale)   # the model's own faults once, not once per candidate
    workers = _resolve_workers(workers, threads)
    per_worker = max(1, (threads or os.cpu_count() or 1) // workers) if workers > 1 else threads
    pool = _worker_pool(workers)
    # progress: the candidates, then each refinement round (at most 4 n runs each), then the search
    runs = _CandidateRuns(model_path, units, scale, len(area), dip_overrides, threads, per_worker, pool, progress,
                          cancel, budget=len(cand) + refine * 4 * n, frame=frame)

    def search(labs):
        return _search_once(runs, labs, hand, area, n, coverage_target, coverage_slack, runner_ups)

    with pool if pool is not None else contextlib.nullcontext():
        t_eval = time.perf_counter()
        kept = runs.evaluate(cand, labels)
        if not any(kept) and not runs.dips:
            raise InputError(model_path, f"no candidate direction can be dipped: {runs.skipped[0]['reason']}")
        keep = np.asarray(kept)
        cand, labels = cand[keep], [lab for lab, k in zip(labels, kept) if k]
        sources = [src for src, k in zip(sources, kept) if k]
        if n > len(cand):
            raise InputError(model_path, f"--auto-directions {n}: only {len(cand)} candidate directions can be "
                             f"dipped (first left out: {runs.skipped[0]['reason']})")
        t_eval = time.perf_counter() - t_eval
        S, cov, choice, dt = search(labels)
        sr = _Search(cand=cand, labels=labels, sources=sources, S=S, cov=cov, choice=choice, t_search=dt)
        _refine(runs, sr, refine, search)
        rep = _choice_report(sr, runs, area, n, t_eval, t_all, threads, workers, settings, dip_overrides)
        progress(1.0, f"chose {', '.join(sr.labels[sr.choice['subset'][k]] for k in sr.choice['order'])}")
        return _in_dip_order(sr, runs, area, rep)


def select(S: np.ndarray, covered: np.ndarray, area: np.ndarray, n: int, *, hand_rows=(),
           coverage_target: float = COVERAGE_TARGET, coverage_slack: float = COVERAGE_SLACK,
           runner_ups: int = 5) -> dict:
    """The search on a (C,F) matrix: the chosen subset and its dip order, the
    runner-ups, the best single dip and the best hand (axis-aligned) set."""
    s_inf = _as_inf(S, covered)
    reachable = np.isfinite(s_inf).any(axis=0)
    surface = area > 0
    kw = dict(reachable=reachable, coverage_target=coverage_target, coverage_slack=coverage_slack)
    hand = None
    if len(hand_rows):
        nh = min(n, len(hand_rows))
        hr = rank_subsets(s_inf, area, nh, allowed_rows=np.asarray(hand_rows), **kw)
        hs = [int(c) for c in hr.best]
        hand = subset_stats(s_inf, area, reachable, hs)
        hand.pop("_region")
        hand["subset"] = hs
        hand["rule"] = (f"the best {nh} of the allowed axis-aligned directions by the same objective (a user "
                        "choosing by hand at best picks this set)")
    # never less coverage than the hand choice: with it among the candidates, the
    # chosen set is then at least as good on both counts (worst stretch, coverage)
    floor = hand["coverage"] if hand is not None and len(hand["subset"]) == n else 0.0
    rk = rank_subsets(s_inf, area, n, coverage_floor=floor, **kw)
    subset = [int(c) for c in rk.best]
    stats = subset_stats(s_inf, area, reachable, subset)
    region = stats.pop("_region")
    order, order_info = dip_order(np.isfinite(s_inf[subset]), region, area)
    single = rank_subsets(s_inf, area, 1, **kw) if n > 1 else rk
    s1 = [int(c) for c in single.best]
    single_stats = subset_stats(s_inf, area, reachable, s1)
    single_stats.pop("_region")
    unreachable = ~reachable & surface
    uncovered = reachable & surface & (region < 0)
    tot = float(area.sum())
    return {"coverage_target": coverage_target, "coverage_slack": coverage_slack,
            "subset": subset, "order": order, "order_info": order_info, "stats": stats, "region": region,
            "ranking": rk, "runner_ups": [rk.row(r) for r in range(1, min(len(rk.order), runner_ups + 1))],
            "single": {"subset": s1, **single_stats}, "hand": hand, "reachable": reachable,
            "unreachable": unreachable, "uncovered": uncovered,
            "unreachable_area_fraction": float(area[unreachable].sum() / tot) if tot > 0 else 0.0,
            "uncovered_area_fraction": float(area[uncovered].sum() / tot) if tot > 0 else 0.0}


def auto_report(cand, labels, S, covered, area, choice, runtimes, dips) -> dict:
    """The report section `auto_directions` (plain JSON values)."""
    s_inf = _as_inf(S, covered)
    reachable = choice["reachable"]
    rk: Ranking = choice["ranking"]

    def name(i):
        return {"candidate": int(i), "label": labels[i], "direction": [float(v) for v in cand[i]]}

    cands = []
    for i in range(len(cand)):
        st = subset_stats(s_inf, area, reachable, [i])
        st.pop("_region")
        st.pop("region_area_fraction")
        # (the mount pose only for the chosen dips: the candidates' would be most of the section)
        cands.append({**name(i), **st, "runtime_s": runtimes[i] if i < len(runtimes) else None})
    sub = choice["subset"]
    ordered = [sub[k] for k in choice["order"]]
    st = choice["stats"]
    chosen = {"dips": [{**name(c), "dip": k + 1, "region_area_fraction": st["region_area_fraction"][sub.index(c)],
                        "pose": getattr(dips[c], "pose", None) if c < len(dips) else None}
                       for k, c in enumerate(ordered)],
              **{k: v for k, v in st.items() if k != "region_area_fraction"}}

    def runner(r):
        return {**r, "labels": [labels[i] for i in r["subset"]]}

    single, hand = dict(choice["single"]), choice["hand"]
    single["labels"] = [labels[i] for i in single["subset"]]
    if hand is not None:
        hand = {**hand, "labels": [labels[i] for i in hand["subset"]]}
    why = (f"of the {len(rk.order)} {'' if rk.exact else 'locally searched '}sets of {len(sub)} directions, "
           f"{int(rk.feasible.sum())} cover at least {100 * rk.coverage_required:.1f} % of the reachable surface "
           f"(the best set reaches {100 * rk.coverage_best:.1f} %); among them "
           f"{', '.join(labels[i] for i in ordered)} has the least worst stretch σ1 = {st['worst_stretch']:.3f}")
    if choice["runner_ups"]:
        r = choice["runner_ups"][0]
        why += (f" (next: {', '.join(labels[i] for i in r['subset'])} with {r['worst_stretch']:.3f} at "
                f"{100 * r['coverage']:.1f} % coverage)")
    return {
        "objective": ("each face takes its chosen direction of least stretch (§3.5.1); a set must cover at least "
                      "min(coverage_target, best coverage of any set of this size) - coverage_slack of the reachable "
                      "surface (reachable: some candidate's film lands there); among those: least worst per-face σ1, "
                      "then more coverage, then least area-weighted mean σ1"),
        "coverage_target": choice["coverage_target"], "coverage_slack": choice["coverage_slack"],
        "coverage_required": rk.coverage_required,
        "search": "exact enumeration of every subset" if rk.exact else "greedy start + single swaps (local optimum)",
        "subsets_scored": int(len(rk.order)),
        "candidates": cands,
        "chosen": chosen,
        "why": why,
        "runner_ups": [runner(r) for r in choice["runner_ups"]],
        "best_single_dip": single,
        "hand_choice": hand,
        "order": choice["order_info"],
        "unreachable": {"area_fraction": choice["unreachable_area_fraction"],
                        "faces": int(choice["unreachable"].sum()),
                        "definition": "model faces (capped bases excluded) no candidate direction's film lands on: "
                                      "deep concavities, self-occlusion, a flat top the film closes over"},
        "not_covered_by_chosen": {"area_fraction": choice["uncovered_area_fraction"],
                                  "faces": int(choice["uncovered"].sum())},
        "surface_area_mm2": float(area.sum()),
    }


# --------------------------------------------------------------------------- hand-over to the pipeline

def directions_info(choice: AutoChoice) -> dict:
    """What the multi-immersion pipeline puts in its report (`directions_choice`):
    the search's account, the dip order's reason, and the unreachable surface as
    face indices (sparse; the per-face mask is AutoChoice.unreachable)."""
    rep = dict(choice.report)
    rep["unreachable"] = {**rep["unreachable"], "face_indices": np.flatnonzero(choice.unreachable).tolist()}
    rep["not_covered_by_chosen"] = {**rep["not_covered_by_chosen"],
                                    "face_indices": np.flatnonzero(choice.uncovered).tolist()}
    return {"auto_directions": rep,
            "dip_order": "chosen by auto_directions.dip_order (K = 1 is dipped first): "
                         + rep["order"]["rule"],
            "directions_in_dip_order": [d.tolist() for d in choice.directions]}


UNREACHABLE_COLOUR = np.array([0.85, 0.1, 0.1])     # no candidate reaches it
UNCOVERED_COLOUR = np.array([0.95, 0.65, 0.1])      # reachable, but none of the chosen dips covers it
REACHED_COLOUR = np.array([0.8, 0.8, 0.82])


def unreachable_vertex_colours(faces: np.ndarray, n_vertices: int, unreachable: np.ndarray,
                               uncovered: np.ndarray | None = None) -> np.ndarray:
    """(V,3) colours of the unreachable-surface map: red on vertices of faces no
    candidate direction reaches, orange where only the chosen set misses, grey elsewhere."""
    col = np.tile(REACHED_COLOUR, (n_vertices, 1))
    if uncovered is not None:
        col[np.unique(faces[np.asarray(uncovered, dtype=bool)])] = UNCOVERED_COLOUR
    col[np.unique(faces[np.asarray(unreachable, dtype=bool)])] = UNREACHABLE_COLOUR
    return col


def write_unreachable_map(path, vertices: np.ndarray, faces: np.ndarray, info: dict) -> None:
    """unreachable.png: four views of the model, red where no candidate direction's
    film lands, orange where the chosen dips miss reachable surface. info: the
    `auto_directions` section of directions_info (face_indices lists)."""
    un = np.zeros(len(faces), dtype=bool)
    un[np.asarray(info["unreachable"]["face_indices"], dtype=np.int64)] = True
    mc = np.zeros(len(faces), dtype=bool)
    mc[np.asarray(info["not_covered_by_chosen"]["face_indices"], dtype=np.int64)] = True
    lines = [f"surface no candidate direction reaches: {100 * info['unreachable']['area_fraction']:.2f} % "
             f"of the area ({len(info['candidates'])} candidates)",
             f"reachable but not covered by the chosen dips: {100 * info['not_covered_by_chosen']['area_fraction']:.2f} %"]
    write_atlas(path, vertices, faces, unreachable_vertex_colours(faces, len(vertices), un, mc), lines,
           [(UNREACHABLE_COLOUR, "unreachable"), (UNCOVERED_COLOUR, "missed by the chosen dips"),
            (REACHED_COLOUR, "covered")])
