"""Placing the model over the film (thesis §3.3, §3.4): the pose, a calibration
file's rigid transform, and the checks the film needs of the model and its place.

Frames and units: mm, degrees. The film frame has its origin at the film centre,
x along the film's width, y along its height, z up, the water at z = 0. The pose
(RX,RY,RZ,TX,TY,TZ) rotates the model about x, then y, then z (fixed axes) about
its bounding-box centre, then puts its footprint centre at (TX, TY) and its
lowest point TZ >= 0 above the water. A calibration file may instead give the
measured rigid transform model -> film as a 4x4 matrix (depth camera + ICP, §3.4).

`pose_model(inp, frame)` loads the model of a HydrographInputs in that place and
checks it against the film and the motor's travel; `read_pose_file`,
`euler_xyz`, `check_normals` and `raw_scaled_vertices` are its parts that the
dip-stretch and direction-search runs use too.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import trimesh

from fabsim.sim import model_io
from fabsim.sim.errors import InputError
from fabsim.sim.files import read_input_text
from fabsim.sim.hydrographics.film import FilmFrame

# the object's footprint must stay this far inside the taped frame
FILM_MARGIN_MM = 2.0


def read_pose_file(path: str) -> dict:
    """Calibration JSON -> {'pose': (RX,RY,RZ,TX,TY,TZ)} or {'matrix': (4,4)}.

    Accepted forms (mm, degrees):
      {"rotation_deg": [RX,RY,RZ], "translation_mm": [TX,TY,TZ]}  same meaning as --pose
      {"pose": [RX,RY,RZ,TX,TY,TZ]}
      {"matrix": [[...4...] x4]}  rigid transform model file (mm after --units/--scale)
                                  -> film frame, e.g. from the depth-camera ICP (§3.4)
    """
    p = Path(path)
    text = read_input_text(p, "pose file")
    try:
        data = json.loads(text)
    except (json.JSONDecodeError, RecursionError) as exc:
        raise InputError(p, f"not a readable JSON pose file ({' '.join(str(exc).split())})") from None
    if not isinstance(data, dict):
        raise InputError(p, "pose file must hold a JSON object")

    def nums(v, n, what):
        try:
            a = np.asarray(v, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise InputError(p, f"'{what}' must be {n} numbers") from None
        if a.size != n or not np.all(np.isfinite(a)):
            raise InputError(p, f"'{what}' must be {n} finite numbers")
        return a

    if "matrix" in data:
        m = nums(data["matrix"], 16, "matrix").reshape(4, 4)
        r = m[:3, :3]
        if (np.abs(r.T @ r - np.eye(3)).max() > 1e-3 or np.linalg.det(r) < 0
                or np.abs(m[3] - [0, 0, 0, 1]).max() > 1e-9):
            raise InputError(p, "'matrix' is not a rigid transform (rotation must be orthonormal with det +1, "
                             "last row 0 0 0 1)")
        return {"matrix": m}
    if "pose" in data:
        return {"pose": tuple(nums(data["pose"], 6, "pose"))}
    if "rotation_deg" in data and "translation_mm" in data:
        return {"pose": tuple(nums(data["rotation_deg"], 3, "rotation_deg"))
                + tuple(nums(data["translation_mm"], 3, "translation_mm"))}
    raise InputError(p, "pose file needs 'matrix', 'pose', or 'rotation_deg' with 'translation_mm'")


def euler_xyz(r: np.ndarray) -> tuple:
    """Degrees (rx, ry, rz) with r = Rz Ry Rx (model_io.rotation_xyz's convention)."""
    ry = -math.asin(max(-1.0, min(1.0, r[2, 0])))
    if abs(r[2, 0]) < 1 - 1e-12:
        rx, rz = math.atan2(r[2, 1], r[2, 2]), math.atan2(r[1, 0], r[0, 0])
    else:  # gimbal lock: rz absorbs the x rotation
        rx, rz = 0.0, math.atan2(-r[0, 1], r[1, 1])
    return tuple(math.degrees(a) for a in (rx, ry, rz))


def placed_pose(model_rotate_deg, pose) -> tuple:
    """The single dip's --pose on a model already turned by `model_rotate_deg` (the
    GUI's Model panel, after --up): RX,RY,RZ of R_pose·R_model, TX,TY,TZ as given.
    Only the rotation composes: the pose re-centres the footprint and sets the height
    after turning, so the turning centre does not matter."""
    r = model_io.rotation_xyz(pose[:3]) @ model_io.rotation_xyz(model_rotate_deg)
    return tuple(float(a) for a in euler_xyz(r)) + tuple(float(v) for v in pose[3:])


def check_normals(path: str, units: str = "mm", scale: float = 1.0) -> None:
    """Eq 3.1 reads θ off the model's normals: a face without a normal (zero
    area) or an inconsistently or inward oriented mesh is an input error here
    (load_mold would repair the orientation silently; the film would then be
    simulated on a model the user did not mean). The file is read as load_mold
    reads it first (model_io.read_raw_mesh): a face index out of range or an
    overflowing coordinate is its one-line error, not a failure in here."""
    raw_v, raw_f = model_io.read_raw_mesh(path, units, scale)
    m = trimesh.Trimesh(vertices=raw_v, faces=raw_f, process=False)
    m.merge_vertices(merge_tex=True, merge_norm=True)
    ext = float(np.ptp(m.vertices, axis=0).max()) if len(m.vertices) else 0.0
    deg = int(np.count_nonzero(m.area_faces <= 1e-12 * max(ext, 1e-300) ** 2))
    if deg:
        raise InputError(path, f"{deg} degenerate faces (zero area, no normal): eq 3.1 needs a normal on every "
                         "face; remove them or repair the mesh")
    if not m.is_winding_consistent:
        raise InputError(path, "flipped normals: the faces are not consistently oriented (some face inwards); "
                         "eq 3.1 needs outward normals")
    if m.is_watertight and m.volume < 0:
        raise InputError(path, "flipped normals: every face points inwards (negative enclosed volume); "
                         "eq 3.1 needs outward normals")


def raw_scaled_vertices(path: str, units: str, scale: float) -> np.ndarray:
    """(n,3) mm: the file's own vertices after --units/--scale, unwelded and unplaced
    (what a calibration matrix model -> film acts on)."""
    raw = model_io.read_mesh_file(path)
    return np.asarray(raw.vertices, dtype=np.float64) * model_io.UNIT_SCALE_MM[units] * float(scale)


def _pose_of(inp) -> tuple[tuple, np.ndarray | None, dict]:
    """The pose asked for: --pose, or a calibration file's pose or matrix.
    Returns (pose RX,RY,RZ,TX,TY,TZ; the 4x4 matrix or None; the report's `pose` entry)."""
    pose_info = {"source": "--pose", "pose": list(inp.pose)}
    matrix = None
    pose = tuple(float(v) for v in inp.pose)
    if inp.pose_file:
        pf = read_pose_file(inp.pose_file)
        if "matrix" in pf:
            matrix = pf["matrix"]
            pose = euler_xyz(matrix[:3, :3]) + (0.0, 0.0, 0.0)
            pose_info = {"source": str(inp.pose_file), "matrix": matrix.tolist(), "rotation_deg": list(pose[:3])}
        else:
            pose = pf["pose"]
            pose_info = {"source": str(inp.pose_file), "pose": list(pose)}
        if matrix is None and pose[5] < 0:
            raise InputError(inp.pose_file, f"TZ = {pose[5]:g} mm: the object must start above the water (TZ >= 0)")
    return pose, matrix, pose_info


def _place_by_matrix(mold, inp, matrix: np.ndarray) -> None:
    """Move the loaded (rotated, centred) model to the measured placement: the
    bounding box of R·v + t (only a translation separates the two)."""
    placed = raw_scaled_vertices(inp.model_path, inp.units, inp.scale) @ matrix[:3, :3].T + matrix[:3, 3]
    lo_t, hi_t = placed.min(axis=0), placed.max(axis=0)
    lo_m, hi_m = mold.vertices.min(axis=0), mold.vertices.max(axis=0)
    shift = np.r_[0.5 * (lo_t[:2] + hi_t[:2]) - 0.5 * (lo_m[:2] + hi_m[:2]), lo_t[2] - lo_m[2]]
    model_io.move_mold(mold, shift)
    if lo_t[2] < 0:
        raise InputError(inp.pose_file, f"the calibrated pose puts the object's lowest point {-lo_t[2]:.1f} mm "
                         "below the water: it must start above the film")


def check_on_film(mold, frame: FilmFrame, travel_mm: float, where, scale: float = 1.0) -> None:
    """InputError (naming `where`) unless the posed model's footprint lies on the
    film, FILM_MARGIN_MM inside its frame, and the motor's travel takes it from
    above the water to fully under. A footprint too large is told the --scale that
    fits (the user's `scale` times the fit factor)."""
    lo, hi = mold.bounds
    ext = hi - lo
    fw, fh = (frame.width_mm, frame.height_mm)
    if ext[0] > fw - 2 * FILM_MARGIN_MM or ext[1] > fh - 2 * FILM_MARGIN_MM:
        centre = 0.5 * (lo[:2] + hi[:2])
        fits = model_io.scale_that_fits(scale, model_io.fit_scale(ext, centre, (fw - 2 * FILM_MARGIN_MM,
                                                                                fh - 2 * FILM_MARGIN_MM)))
        raise InputError(where, f"object footprint {ext[0]:.1f} x {ext[1]:.1f} mm is larger than the film "
                         f"({frame.describe()}, less {FILM_MARGIN_MM:g} mm margins)"
                         + (f": {fits} fits (or --fit)" if fits else ""))
    corners = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
    if not np.all(frame.contains(corners, FILM_MARGIN_MM)):
        raise InputError(where, f"the pose puts the object's footprint x {lo[0]:.1f}..{hi[0]:.1f}, "
                         f"y {lo[1]:.1f}..{hi[1]:.1f} mm outside the film ({frame.describe()} centred on 0,0, "
                         f"{FILM_MARGIN_MM:g} mm margin)")
    if lo[2] >= travel_mm:
        raise InputError(where, f"the object starts {lo[2]:.1f} mm above the water but the motor travels only "
                         f"{travel_mm:g} mm (--travel): it never reaches the water")
    if hi[2] > travel_mm:
        raise InputError(where, f"the object's top is {hi[2]:.1f} mm above the water but the motor travels only "
                         f"{travel_mm:g} mm (--travel): it never goes fully under")


def pose_model(inp, frame: FilmFrame) -> tuple["model_io.MoldMesh", dict]:
    """Load the model of `inp` (a HydrographInputs) and place it in the film
    frame; checks it against the film. Returns (the posed MoldMesh, mm, water
    z = 0 at the start; the report's `pose` entry)."""
    pose, matrix, pose_info = _pose_of(inp)
    rx, ry, rz, tx, ty, tz = pose
    # load_mold rotates about the bounding-box centre, centres the footprint at
    # the offset and puts the lowest point on z = 0: exactly the pose's meaning.
    # Its work-area check is the thermoformer's; the film check is below.
    check_normals(inp.model_path, inp.units, inp.scale)
    up = inp.up
    if matrix is not None:
        # a measured matrix turns the file's own frame: nothing to stand up before it
        if up not in (None, "z"):
            raise InputError(inp.pose_file, f"the pose file's matrix places the model file's own frame: drop --up {up}")
        up = "z"
    if inp.fit and matrix is not None:
        raise InputError(inp.pose_file, "--fit cannot resize a model placed by a measured pose file's matrix")
    film_box = (frame.width_mm - 2 * FILM_MARGIN_MM, frame.height_mm - 2 * FILM_MARGIN_MM)
    mold = model_io.load_mold(inp.model_path, texture=inp.texture_path, units=inp.units, scale=inp.scale,
                             rotate_deg=(rx, ry, rz), offset_mm=(tx, ty), work_area_mm=1e9, up=up,
                             base_cut_setting=inp.base_cut,
                             physics_step_mm=inp.contour_edge_mm if inp.simplify else None,
                             fit_mm=film_box if inp.fit else None)
    pose_info["up"] = mold.up
    if matrix is None:
        model_io.move_mold(mold, (0.0, 0.0, tz))
    else:
        _place_by_matrix(mold, inp, matrix)
    check_on_film(mold, frame, inp.travel_mm, inp.pose_file or inp.model_path, inp.scale)
    pose_info["start_gap_mm"] = float(mold.bounds[0][2])
    return mold, pose_info
