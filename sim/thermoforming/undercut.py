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
