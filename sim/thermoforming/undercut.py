"""The undercut map of a placed mold: the surface a sheet coming down
vertically onto the mold (§4.3.2) cannot reach.

A mold point is undercut when it stands above the bed and its outward normal
points down or mold overhangs it (a vertical ray upwards from it meets the
mold again): under a belly, under a chin, the inner sides of legs below the
body. The kernel is the core's `mold_undercut` (core/sheet/mold_undercut.h, a
ray cast on the mold's BVH per face sample); here only the areas are summed.
A function of the placed mold alone, so it can rank orientations before any
run.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fabsim import _core

from fabsim.sim.thermoforming.mold_sdf import mold_bvh
from fabsim.sim.thermoforming.sheet_forming import triangle_areas

# samples less than this above the bed stand on it (the mold's base) [mm]
BED_TOLERANCE_MM = 1e-3


@dataclass
class UndercutMap:
    """face_undercut      (m,) fraction in [0,1] of each mold face a sheet from above cannot reach
    face_above_bed    (m,) fraction in [0,1] of each face above the bed
    area_mm2          undercut area
    surface_mm2       the mold's surface area above the bed
    """

    face_undercut: np.ndarray
    face_above_bed: np.ndarray
    area_mm2: float
    surface_mm2: float

    @property
    def fraction(self) -> float:
        """Undercut area over the surface above the bed (0 for no surface)."""
        return self.area_mm2 / self.surface_mm2 if self.surface_mm2 > 0 else 0.0


def undercut_map(vertices: np.ndarray, faces: np.ndarray, bed_z: float = 0.0, bvh=None) -> UndercutMap:
    """The undercut of the mold (vertices (n,3) mm, z up, placed on the bed at
    bed_z; faces (m,3), outward normals). bvh: the mold's MeshBVH if already built."""
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int32)
    bvh = bvh if bvh is not None else mold_bvh(v, f)
    under, above = (np.asarray(a) for a in _core.mold_undercut(bvh, float(bed_z), BED_TOLERANCE_MM))
    area = triangle_areas(v, f)
    return UndercutMap(face_undercut=under, face_above_bed=above, area_mm2=float(area @ under),
                       surface_mm2=float(area @ above))


def rotation_to_up(up: np.ndarray) -> np.ndarray:
    """(3,3) the rotation taking the unit direction `up` to +z (the shortest one;
    a half turn about x for up = -z)."""
    u = np.asarray(up, dtype=np.float64)
    u = u / np.linalg.norm(u)
    z = np.array([0.0, 0.0, 1.0])
    c = float(u @ z)
    if c < -1.0 + 1e-12:
        return np.diag([1.0, -1.0, -1.0])
    k = np.cross(u, z)
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + kx + kx @ kx / (1.0 + c)


def undercut_with_up(vertices: np.ndarray, faces: np.ndarray, up) -> UndercutMap:
    """The undercut of the mold (vertices (n,3) mm, faces (m,3)) stood on the bed with
    its direction `up` (3,) pointing up: rotated so, then lowered onto the bed (z = 0).
    For choosing an orientation: the one with the smallest area_mm2 or fraction."""
    v = np.asarray(vertices, dtype=np.float64) @ rotation_to_up(up).T
    v[:, 2] -= v[:, 2].min()
    return undercut_map(v, faces, 0.0)
