"""Benchmark: what a big scan costs to load (issue 17 part 3).

A scan-like closed surface of 0.1, 0.5 and 2 million triangles (a bumpy sphere of
60 mm with vertex colours, made on the fly as a binary PLY: `scan_sphere`) is loaded
for thermoforming (load_mold with the SDF's 2 mm step: simplified for the physics)
in a fresh process each, which reports its load time and peak resident memory
(ru_maxrss): the figures a user's first run pays. No error column: the reference is
the simplified mesh's distance to the full one (its Hausdorff-like maximum over the
simplified vertices, mm), which must stay well under the 2 mm voxel.
"""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Callable

import numpy as np
import trimesh

PIPELINE = "big_scans"
SIZES_FULL = (100_000, 500_000, 2_000_000)
SIZES_QUICK = (100_000,)
SCAN_RADIUS_MM = 30.0
SDF_STEP_MM = 2.0   # thermoforming's default voxel (ThermoformInputs.sdf_voxel_mm)

# run in a fresh process: its peak memory is the load's, not the bench's
_MEASURE = """
import json, resource, sys, time
import numpy as np
from fabsim import _core
from fabsim.sim import model_io
t = time.perf_counter()
m = model_io.load_mold(sys.argv[1], physics_step_mm=float(sys.argv[2]))
dt = time.perf_counter() - t
full = m.full if m.full is not None else m
d = np.asarray(_core.MeshBVH(full.vertices, full.faces).closest_points(m.vertices)[0])
print(json.dumps({"load_s": dt, "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
                  "triangles_in": m.triangles_in, "triangles_physics": len(m.faces), "reason": m.physics_reason,
                  "distance_max_mm": float(d.max())}))
"""


def scan_sphere(triangles: int, path: Path, radius_mm: float = SCAN_RADIUS_MM) -> int:
    """Write a closed bumpy sphere of about `triangles` triangles with vertex colours to
    `path` (binary PLY, mm): a cube's six n x n grids pushed onto the sphere (no poles,
    vertex valence 3 to 6 like a scan), radius modulated by 3 % bumps and 0.2 % noise.
    Returns the triangle count written (12 n²)."""
    n = max(1, int(round(math.sqrt(triangles / 12.0))))
    g = np.arange(n + 1)
    a, b = (x.ravel() for x in np.meshgrid(g, g, indexing="ij"))
    pts, quads = [], []
    for axis in range(3):
        for side in (0, n):
            p = np.zeros((len(a), 3), dtype=np.int64)
            p[:, axis], p[:, (axis + 1) % 3], p[:, (axis + 2) % 3] = side, a, b
            base = sum(len(q) for q in pts)
            idx = (base + np.arange(len(a))).reshape(n + 1, n + 1)
            quads.append(np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], axis=-1).reshape(-1, 4))
            pts.append(p)
    lattice, inverse = np.unique(np.concatenate(pts), axis=0, return_inverse=True)
    q = inverse.reshape(-1)[np.concatenate(quads)]
    faces = np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])
    u = lattice * (2.0 / n) - 1.0
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    noise = np.random.default_rng(0).standard_normal(len(u))
    r = radius_mm * (1.0 + 0.03 * np.sin(7 * u[:, 0]) * np.cos(5 * u[:, 1]) + 0.002 * noise)
    v = u * r[:, None]
    tri = v[faces]
    outward = np.einsum("ij,ij->i", np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), tri.mean(axis=1)) > 0
    faces[~outward] = faces[~outward][:, ::-1]
    colours = np.c_[np.round(255 * (0.5 + 0.5 * u)).astype(np.uint8), np.full(len(u), 255, np.uint8)]
    trimesh.Trimesh(v, faces, vertex_colors=colours, process=False).export(str(path), encoding="binary")
    return len(faces)


def measure_load(path: Path, step_mm: float = SDF_STEP_MM) -> dict:
    """Load `path` as thermoforming does in a fresh Python process: its load time (s), peak
    resident memory (MB), triangles in and used, the reason, and the simplified surface's
    largest distance to the full one (mm)."""
    out = subprocess.run([sys.executable, "-c", _MEASURE, str(path), str(step_mm)], capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def run(quick: bool, scene_dir: Path, threads: int | None, progress: Callable[[float, str], None] | None = None,
        config=None) -> list[dict]:
    """One point per mesh size (SIZES_QUICK or SIZES_FULL; `config`: a tuple of sizes)."""
    sizes = config or (SIZES_QUICK if quick else SIZES_FULL)
    points = []
    for i, n in enumerate(sizes):
        if progress:
            progress(i / len(sizes), f"big scan of {n} triangles")
        path = Path(scene_dir) / f"scan_{n}.ply"
        written = scan_sphere(n, path)
        m = measure_load(path)
        points.append({"pipeline": PIPELINE, "case": "load", "case_title": "Big scans: load time and peak memory",
                       "label": f"{written / 1e6:.2g} M triangles", "parameters": {"triangles": written,
                                                                                "physics_step_mm": SDF_STEP_MM},
                       "runtime_s": m["load_s"], "error": m["distance_max_mm"],
                       "error_kind": "simplified surface's largest distance to the full one, mm",
                       "reference": "the full mesh", "details": m})
        path.unlink()
    return points


def markdown(points: list[dict]) -> str:
    """The load table: triangles in and used, load time, peak memory, distance."""
    rows = ["| triangles in | triangles for the physics | load s | peak MB | max distance mm |",
            "|---:|---:|---:|---:|---:|"]
    for p in points:
        d = p["details"]
        rows.append(f"| {d['triangles_in']} | {d['triangles_physics']} | {d['load_s']:.1f} | "
                    f"{d['peak_rss_mb']:.0f} | {d['distance_max_mm']:.3f} |")
    return "\n".join(rows) + "\n"
