"""The solid the sheet meets: the mold resting on the bed, as a signed distance
field on a voxel grid (thesis §4.3.1.3: 2 mm voxels, trilinear) for contact,
and as an exact BVH for closest points (pattern, error estimates).

The bed (the former's platen) is the half-space z < 0: the sheet is pulled
onto it around the mold, so it is part of the solid. The field is
min(d_mold, z), the exact union of the two.
"""
from __future__ import annotations


import numpy as np

from fabsim import _core

from fabsim.sim.thermoforming.sheet_forming import SdfField


def mold_bvh(vertices: np.ndarray, faces: np.ndarray):
    return _core.MeshBVH(np.ascontiguousarray(vertices, dtype=np.float64),
                         np.ascontiguousarray(faces, dtype=np.int32))


def mold_sdf_field(bvh, bounds_min: np.ndarray, bounds_max: np.ndarray, voxel_mm: float,
                   margin_voxels: int = 2, order: int = 1, bed_z: float | None = 0.0,
                   vertices: np.ndarray | None = None, faces: np.ndarray | None = None) -> SdfField:
    """Sample the signed distance to the mold on a grid covering the box
    [bounds_min, bounds_max] (mm) plus `margin_voxels` on every side; the bed
    (z < bed_z) stays analytic beside it."""
    h = float(voxel_mm)
    lo = np.asarray(bounds_min, dtype=np.float64) - margin_voxels * h
    hi = np.asarray(bounds_max, dtype=np.float64) + margin_voxels * h
    dims = np.maximum(2, np.ceil((hi - lo) / h).astype(int) + 1)
    values = np.asarray(_core.build_sdf_grid(bvh, lo, h, dims.astype(np.int32)))
    exposed = bvh if vertices is None else exposed_surface_bvh(vertices, faces, bed_z) or bvh
    return SdfField(values=np.ascontiguousarray(values), origin=lo, h=h, order=order, bed_z=bed_z,
                    exact_mold=bvh.signed_distance, closest_mold=exposed.closest_points)


def exposed_surface_bvh(vertices: np.ndarray, faces: np.ndarray, bed_z: float | None, tol_mm: float = 1e-3):
    """BVH of the mold's faces the sheet can reach: all but those lying on the
    bed and facing down (the base). Attachment projects onto these: projecting
    a point near the foot onto the base would send it through the bed.
    None when there is nothing to leave out."""
    if bed_z is None:
        return None
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    tri = v[f]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    on_bed = (tri[:, :, 2] <= bed_z + tol_mm).all(axis=1) & (n[:, 2] < 0)
    if not on_bed.any() or on_bed.all():
        return None
    return mold_bvh(v, f[~on_bed])

