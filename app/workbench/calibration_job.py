"""The calibration panel's work, without Qt: read a depth scan (PLY / PCD /
XYZ), run devices/calibration.calibrate (markers + robust ICP), and give the
view what it shows: the scan in the film frame with each point's residual, the
object's model at the found pose, and the pose file.

`run_calibration(...) -> CalibrationOutcome` runs in the GUI's worker thread.
`write_pose_file(result, path)` writes the calibration JSON that
`fabsim hydrograph --pose-file` reads (devices/PROTOCOL.md §4), atomically.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from fabsim.devices import calibration as C
from fabsim.sim.errors import Cancelled
from fabsim.sim.files import atomic_output_file

MAX_SHOWN_POINTS = 80_000   # the viewport shows at most this many scan points (every k-th)
RESIDUAL_REACH_MM = 5.0      # farther than this from the object and the markers: not part of either (NaN)


@dataclass
class CalibrationOutcome:
    result: dict                 # calibrate()'s dict: matrix (model -> film), residual, uncertainty, ...
    points_film: np.ndarray      # (k, 3) mm, scan points shown, film frame
    residual_mm: np.ndarray      # (k,) point-to-plane distance to the object or the markers; NaN: neither
    near_object: np.ndarray      # (k,) bool, the point belongs to the object (else markers / nothing)
    model_vertices: np.ndarray   # (v, 3) mm, the model at the found pose (film frame)
    model_faces: np.ndarray      # (f, 3)


def scan_residuals(points_film: np.ndarray, model, T_model_to_film: np.ndarray, pyramids,
                   reach_mm: float = RESIDUAL_REACH_MM) -> tuple[np.ndarray, np.ndarray]:
    """Each scan point's distance to the surface it belongs to, as the ICP
    measures it: |n·(p − q)| with q the nearest surface sample and n its normal,
    against the object (model samples moved by the pose) and the markers
    (pyramids in the film frame); NaN where both are farther than reach_mm
    (water, outliers). Returns (residual (N,), near_object (N,) bool)."""
    from scipy.spatial import cKDTree

    R, t = T_model_to_film[:3, :3], T_model_to_film[:3, 3]
    surfaces = [(model.points @ R.T + t, model.normals @ R.T)]
    mk = C.markers_model(pyramids, n_each=1500)
    surfaces.append((mk.points, mk.normals))
    best = np.full(len(points_film), np.inf)
    res = np.full(len(points_film), np.nan)
    obj = np.zeros(len(points_film), bool)
    for k, (q, n) in enumerate(surfaces):
        d, i = cKDTree(q).query(points_film, distance_upper_bound=reach_mm)
        ok = np.isfinite(d) & (d < best)
        r = np.abs(np.einsum("ij,ij->i", points_film[ok] - q[i[ok]], n[i[ok]]))
        res[ok], best[ok] = r, d[ok]
        obj[ok] = k == 0
    return res, obj


def run_calibration(scan_path: str, model_path: str, units: str = "mm", scale: float = 1.0,
                    scan_units: str = "mm", markers_path: str | None = None, voxel_mm: float = 1.5,
                    viewpoint=(0.0, 0.0, 0.0), progress=None, cancel=None, up: str | None = None) -> CalibrationOutcome:
    """Scan + model (+ markers file) -> CalibrationOutcome. InputError /
    CalibrationError (one line naming the file) on bad input or a scan that does
    not show the object."""
    progress = progress or (lambda f, m: None)
    cancel = cancel or (lambda: False)
    progress(0.02, "reading the scan")
    pyr = C.load_markers(markers_path)
    pts = C.load_scan(scan_path, units=scan_units)
    model = C.load_model(model_path, units=units, scale=scale, up=up)
    if cancel():
        raise Cancelled("cancelled")
    progress(0.1, f"registering {len(pts)} scan points (markers, then the object)")
    res = C.calibrate(pts, model, pyr, voxel_mm=voxel_mm, scan_name=scan_path, viewpoint=viewpoint)
    res["model_file"] = str(model_path)
    res["model_units"], res["model_scale"] = units, float(scale)
    if cancel():
        raise Cancelled("cancelled")
    progress(0.9, "residual map")
    T = np.asarray(res["matrix"], float)
    S = np.asarray(res["scan_to_film"], float)
    shown = pts[:: max(1, int(np.ceil(len(pts) / MAX_SHOWN_POINTS)))]
    film = shown @ S[:3, :3].T + S[:3, 3]
    r, obj = scan_residuals(film, model, T, pyr)
    mv = np.asarray(model.mesh.vertices, float) @ T[:3, :3].T + T[:3, 3]
    progress(1.0, "calibration done")
    return CalibrationOutcome(res, film, r, obj, mv, np.asarray(model.mesh.faces, np.int64))


def write_pose_file(result: dict, path: str | Path) -> Path:
    """The calibration JSON (`{"matrix": 4x4 model -> film, ...diagnostics}`) that
    `fabsim hydrograph --pose-file` reads; temp file beside it, then renamed over it
    (sim/files.atomic_output_file: only a regular file is replaced, a link's target).
    InputError naming the file when it cannot be written."""
    path = Path(path)
    with atomic_output_file(path, "pose file") as tmp:
        with open(tmp, "w") as fh:
            json.dump(result, fh, indent=2)
            fh.flush()
            os.fsync(fh.fileno())
    return path
