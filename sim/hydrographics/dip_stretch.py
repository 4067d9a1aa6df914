"""The film's stretch on the model for one dipping direction (thesis §3.5.1,
eq 3.6): the first step of multi-immersion hydrographics.

`dip_stretch(model, direction)` mounts the model so that `direction` points
straight down into the water, runs one single-immersion simulation (by default
the fast Stokes model at coarse settings) and returns σ1 — the largest
singular value of the film->surface Jacobian — per model triangle and per
model vertex, and which triangles the film reached.

Direction convention (also in the README):
  * `direction` is a vector in the MODEL's frame: the model file's coordinates
    after --units/--scale, z up, exactly as sim/mold_io loads it. It is the way
    the object travels into the water; (0,0,-1) is the plain dip with the model
    as it sits in its file (the same as `fabsim hydrograph --pose 0,0,0,...`).
  * The mount holds the model from its +z side (the clamp of §3.4 grips the
    top, which goes under last). A direction with d_z >= 0 would put the
    clamp side first or level with the part going in first: it "points up out
    of the water" and is rejected (InputError), as are zero / non-finite ones.
    Multi-immersion of a placed model (--up, --rotate) passes `mount_up`, the
    placed model's +z in the file's frame: the rule is then d·mount_up < 0.
  * The pose: the smallest rotation R that turns `direction` onto −z (the
    motor's travel), then, about the vertical, 0° or 90° — whichever leaves the
    footprint more room on the film — then the footprint centred on the film
    centre with the lowest point START_GAP_MM above the water, like a
    calibrated mount. It is returned as a `--pose-file` JSON object
    {"matrix": 4x4 model -> film, ...}.

Indexing: V, F are the model as `model_io.load_mold(model, units, scale)`
returns it (merged by position, degenerate faces dropped, outward-oriented,
and translated: footprint centred, lowest point on z = 0 — a translation only,
so directions mean the same; the pose matrix maps the file's own coordinates).
Those are the same arrays for every direction: load_mold welds and orients
before it rotates, and rotation keeps the vertex order; the orientation pass
may reverse a face's corner order, never its set of vertices (checked per
call). An open base is capped only where it lies on the bed of the ROTATED
model, so a model with an open base can be dipped only straight down
(direction (0,0,-1)); other directions give an InputError naming the file.
Capped faces are never printed: their stretch is NaN and they are not covered.

Per triangle: each cell triangle (pixel, right, up) of the printer-pixel map
φ whose three pixels landed gives σ1 by eq 3.6 (hydro_pixel_map.stretch_on_grid,
the same Jacobian as the single run's stretch.png). The pixel map is the
lattice interpolated where the film stays whole, and one tracked particle per
pixel where it tears, so it also resolves the heavily stretched parts. A model
triangle's σ1 is the mean over the pixel triangles whose first pixel landed
on it. A pixel triangle with a 3D edge longer than TEAR_STRETCH pixels is torn
(the film parted there, or spans a gap) and left out of that mean; a model
triangle with only torn samples gets σ1 = TEAR_STRETCH (at least that much).
A model triangle is covered where film pixels landed on it, or where all
three of its vertices touch such triangles (the pixels are sparser than the
mesh where the film stretches); covered triangles without a σ1 of their own
take the mean of their neighbours' (through shared vertices, repeated until
filled). Per vertex: the mean over incident covered triangles (§3.5.1).

Fast settings (FAST_SETTINGS, measured on the cow at scale 60, ~100 mm, three
directions, against the default settings which take 9-10 s per dip): about
1.1-1.7 s per dip, per-vertex σ1 within 2.3 % (median; 17 % at the 90th
percentile), 2-4.5 % of the vertices covered in one and not the other, the
least-stretch direction the same at 94 % of the vertices. SEARCH_SETTINGS
(coarser, for searches over many directions): 0.45 s, 4.5 % / 27 %, 6-11 %,
90 %.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, fields

import numpy as np

from fabsim.sim import model_io
from fabsim.sim.base_cut import BASE_CUT_AUTO
from fabsim.sim.errors import InputError
from fabsim.sim.hydrographics.inputs import FILM_SIZES_MM, format_direction, HydrographInputs, parse_direction
from fabsim.sim.hydrographics.pipeline import hydrograph
from fabsim.sim.hydrographics.placement import euler_xyz, raw_scaled_vertices
from fabsim.sim.hydrographics.pixel_map import LANDED, stretch_on_grid

# the object's lowest point starts this far above the water (mm)
START_GAP_MM = 1.0
# coarse settings of the fast stretch (`fast=True`): one run on the bundled cow
# (~100 mm) takes 1-2 s on this machine; the module doc says how the stretch
# compares with the default settings
FAST_SETTINGS = {"film_model": "stokes", "dpi": 50, "track_spacing_mm": 1.0, "depth_step_mm": 1.0,
                 "contour_edge_mm": 1.0, "max_area_mm2": 100.0, "pixel_map": "lattice", "preview": False}
# coarser still, for searches over many candidate directions (pass as overrides)
SEARCH_SETTINGS = {"dpi": 25, "track_spacing_mm": 1.5, "depth_step_mm": 1.5, "contour_edge_mm": 1.5}
# a printer-pixel triangle of the map whose 3D edge exceeds this many pixels is
# torn (the film parted there, or spans a gap): its σ1 is not an affine stretch
TEAR_STRETCH = 8.0


@dataclass
class DipStretch:
    """The film's stretch on the model for one dipping direction.

    direction       (3,) unit vector, model frame: the way the object travels into the water
    pose            {"matrix": 4x4 list model -> film frame, "rx_ry_rz_deg": [..], "t_mm": [..], ...}:
                    the form read_pose_file / `--pose-file` accepts
    face_stretch    (F,) σ1 per model triangle (eq 3.6); NaN where the film never landed
    vertex_stretch  (V,) mean of face_stretch over incident covered triangles; NaN where none
    face_covered    (F,) bool, film landed on the triangle
    runtime_s       wall time of the call
    report          the single run's report dict
    vertex_covered  (V,) bool, some incident triangle is covered
    face_sampled    (F,) bool, film particles landed on the triangle itself (not filled in)
    """

    direction: np.ndarray
    pose: dict
    face_stretch: np.ndarray
    vertex_stretch: np.ndarray
    face_covered: np.ndarray
    runtime_s: float
    report: dict
    vertex_covered: np.ndarray | None = None
    face_sampled: np.ndarray | None = None


def _rotation_to_down(d: np.ndarray) -> np.ndarray:
    """Smallest rotation R with R d = (0, 0, -1) (Rodrigues; d unit, d_z < 0)."""
    down = np.array([0.0, 0.0, -1.0])
    axis = np.cross(d, down)
    s = float(np.linalg.norm(axis))
    c = float(d @ down)
    if s < 1e-15:
        # d = -z, or d = +z (a model placed upside down in its file): a half turn about x
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    k = axis / s
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * kx + (1 - c) * (kx @ kx)


def _rz(deg: float) -> np.ndarray:
    a = math.radians(deg)
    return np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0], [0.0, 0.0, 1.0]])


def dip_pose(vertices: np.ndarray, direction, film_size_mm=(210.0, 297.0), start_gap_mm: float = START_GAP_MM,
             mount_up=None) -> dict:
    """The mount pose for one dip (see the module doc).

    vertices (n,3) mm, the model file's vertices after units/scale (model_vertices());
    direction (3,) (validated here); mount_up (3,) the side the mount grips, file frame
    (None: +z; multi-immersion passes the placed model's +z, see parse_direction).
    Returns {"matrix": 4x4 list (model -> film), "rx_ry_rz_deg": [3] (the --pose
    rotation about the bounding-box centre), "t_mm": [3] (the matrix' translation),
    "pose": [6] (the equivalent --pose RX,RY,RZ,TX,TY,TZ), "roll_deg": 0 or 90,
    "direction_model": [3]}.
    """
    d = parse_direction(direction, mount_up=mount_up)
    r0 = _rotation_to_down(d)
    best = None
    for roll in (0.0, 90.0):
        r = _rz(roll) @ r0
        p = vertices @ r.T
        ext = np.ptp(p, axis=0)
        room = max(ext[0] / film_size_mm[0], ext[1] / film_size_mm[1])
        if best is None or room < best[0] - 1e-9:
            best = (room, roll, r, p)
    _, roll, r, p = best
    lo, hi = p.min(axis=0), p.max(axis=0)
    t = np.array([-0.5 * (lo[0] + hi[0]), -0.5 * (lo[1] + hi[1]), start_gap_mm - lo[2]])
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = r, t
    rot = euler_xyz(r)
    return {"matrix": m.tolist(), "rx_ry_rz_deg": list(rot), "t_mm": t.tolist(),
            "pose": list(rot) + [0.0, 0.0, float(start_gap_mm)], "roll_deg": roll,
            "direction_model": d.tolist(),
            "meaning": "matrix: rigid transform model (mm, after --units/--scale) -> film frame (origin at the film "
                       "centre, z up, water at z = 0); the dipping direction of the model frame points to -z"}


def load_reference(model_path: str, units: str = "mm", scale: float = 1.0,
                   base_cut: str = BASE_CUT_AUTO) -> "model_io.MoldMesh":
    """The model as every direction's results index it (model frame, model_io.load_mold);
    base_cut as HydrographInputs.base_cut (the dips must cut the same base)."""
    # the file's own frame (up z), which the dips' poses turn
    return model_io.load_mold(model_path, units=units, scale=scale, work_area_mm=1e9, up="z",
                              base_cut_setting=base_cut)


def model_vertices(model_path: str, units: str = "mm", scale: float = 1.0) -> np.ndarray:
    """(n,3) mm: the model file's vertices after units/scale, the frame of the
    pose matrix (read_pose_file's 'matrix' maps these to the film frame)."""
    return raw_scaled_vertices(str(model_path), units, scale)


def _same_triangles(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and np.array_equal(np.sort(a, axis=1), np.sort(b, axis=1))


def _vertex_face_mean(faces: np.ndarray, nv: int, value: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """(V,) mean of value over incident faces where ok; NaN where none."""
    s = np.zeros(nv)
    c = np.zeros(nv)
    w = np.where(ok, value, 0.0)
    for k in range(3):
        np.add.at(s, faces[:, k], w)
        np.add.at(c, faces[:, k], ok.astype(np.float64))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(c > 0, s / np.maximum(c, 1), np.nan)


def face_stretch_from_run(res, capped: np.ndarray, tear_stretch: float = TEAR_STRETCH):
    """Per model triangle σ1, covered and sampled masks from a HydrographResult
    (see the module doc). capped (F,) bool: faces that are never printed.
    Returns (face_stretch (F,), covered (F,) bool, sampled (F,) bool, torn_fraction)."""
    nf, nv = len(res.mold.faces), len(res.mold.vertices)
    faces = res.mold.faces
    landed = res.status == LANDED
    gface = np.where(landed, res.landed_face, -1)
    px = float(res.pixel_mm)
    # σ1 of every printer-pixel cell triangle (pixel, right, up) whose corners
    # all landed, eq 3.6; a 3D edge longer than tear_stretch pixels is a tear
    s = stretch_on_grid(res.landed_point, landed, px, px, tear_stretch * px)
    tri = np.zeros(landed.shape, dtype=bool)
    tri[:-1, :-1] = landed[:-1, :-1] & landed[:-1, 1:] & landed[1:, :-1]
    torn = tri & ~np.isfinite(s)
    ok = tri & ~torn
    ssum = np.bincount(gface[ok].astype(np.int64), weights=s[ok], minlength=nf)
    scnt = np.bincount(gface[ok].astype(np.int64), minlength=nf).astype(np.float64)
    tcnt = np.bincount(gface[torn].astype(np.int64), minlength=nf)
    max_stretch = float(tear_stretch)
    # sampled: printer pixels landed on the triangle
    sampled = np.zeros(nf, dtype=bool)
    sampled[np.unique(gface[landed])] = True
    sampled &= ~capped
    vtouch = np.zeros(nv, dtype=bool)
    vtouch[faces[sampled].reshape(-1)] = True
    covered = (sampled | vtouch[faces].all(axis=1)) & ~capped
    with np.errstate(invalid="ignore", divide="ignore"):
        fs = np.where(scnt > 0, ssum / np.maximum(scnt, 1), np.nan)
    # only torn lattice triangles landed here: at least the tear threshold
    fs[(scnt == 0) & (tcnt > 0)] = max_stretch
    fs[~covered] = np.nan
    # fill covered triangles without a σ1 of their own from their neighbours
    for _ in range(64):
        miss = covered & ~np.isfinite(fs)
        if not miss.any():
            break
        vm = _vertex_face_mean(faces, nv, np.nan_to_num(fs), np.isfinite(fs))
        vf = vm[faces]
        n_ok = np.isfinite(vf).sum(axis=1)
        cand = np.where(n_ok > 0, np.nansum(vf, axis=1) / np.maximum(n_ok, 1), np.nan)
        fill = miss & np.isfinite(cand)
        if not fill.any():
            break
        fs[fill] = cand[fill]
    return fs, covered, sampled, float(torn.sum() / max(int(tri.sum()), 1))


def dip_stretch(model_path: str, direction, *, units="mm", scale=1.0, fast=True, threads=None,
                progress=None, cancel=None, mount_up=None, **hydrograph_overrides) -> DipStretch:
    """Simulate one dip in `direction` and return the film's stretch on the model.

    model_path  closed model file (OBJ, PLY, STL, OFF, GLB), units/scale as for `fabsim hydrograph`
    direction   3 numbers, model frame (see the module doc); d·mount_up must be < 0
    mount_up    the side the mount grips, file frame (None: +z; a placed model's +z, see dip_pose)
    fast        True: Stokes at FAST_SETTINGS (a second or so on a ~100 mm model);
                False: HydrographInputs' defaults (dpi 300, 0.5 mm lattice and depth step)
    hydrograph_overrides  any HydrographInputs field (film_size_mm, film_model, dpi, ...), applied last;
                'pose' and 'pose_file' are set here and cannot be overridden
    progress(fraction, message), cancel() -> bool: as for hydrograph().
    Raises InputError (bad direction, model, or a pose that does not fit the film), SolverError, Cancelled.
    """
    t0 = time.perf_counter()
    d = parse_direction(direction, mount_up=mount_up)
    for k in ("pose", "pose_file", "model_path", "units", "scale", "threads"):
        if k in hydrograph_overrides:
            raise InputError(None, f"dip_stretch sets '{k}' itself (got it in the overrides)")
    allowed = {f.name for f in fields(HydrographInputs)}
    bad = sorted(set(hydrograph_overrides) - allowed)
    if bad:
        raise InputError(None, f"unknown hydrograph setting(s): {', '.join(bad)}")
    ref = load_reference(model_path, units, scale, hydrograph_overrides.get("base_cut", BASE_CUT_AUTO))
    if ref.open_base_loops and not np.allclose(d, [0.0, 0.0, -1.0]):
        raise InputError(model_path, f"the model has an open base ({ref.open_base_loops} loop(s), capped for a "
                         f"straight dip); dipped towards {format_direction(d)} the cap would not lie at the bottom: close the "
                         "mesh to dip it in other directions")
    settings = dict(FAST_SETTINGS) if fast else {"preview": False}
    settings.update(hydrograph_overrides)
    film_size = settings.get("film_size_mm", FILM_SIZES_MM["a4"])
    pose = dip_pose(model_vertices(model_path, units, scale), d, film_size, mount_up=mount_up)
    # (simplify=False: every direction's faces must be the reference's)
    inp = HydrographInputs(model_path=str(model_path), units=units, scale=scale, up="z", pose=tuple(pose["pose"]),
                           threads=threads, simplify=False, **settings)
    res = hydrograph(inp, progress, cancel)
    if not _same_triangles(res.mold.faces, ref.faces):
        raise InputError(model_path, "the mesh loads with different triangles in this pose (an open base capped "
                         "differently): multi-immersion needs a closed model")
    fs, covered, sampled, torn_frac = face_stretch_from_run(res, ref.capped_faces)
    vs = _vertex_face_mean(ref.faces, len(ref.vertices), np.nan_to_num(fs), covered & np.isfinite(fs))
    vcov = np.zeros(len(ref.vertices), dtype=bool)
    vcov[ref.faces[covered].reshape(-1)] = True
    report = res.report.finish(ok=True)
    return DipStretch(direction=d, pose=pose, face_stretch=fs, vertex_stretch=vs, face_covered=covered,
                      runtime_s=time.perf_counter() - t0, report=report, vertex_covered=vcov, face_sampled=sampled)
