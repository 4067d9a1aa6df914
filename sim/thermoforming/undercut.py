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
from fabsim.sim.model_io import rotation_to_up, rotation_xyz, UP_AXES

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


def undercut_with_up(vertices: np.ndarray, faces: np.ndarray, up) -> UndercutMap:
    """The undercut of the mold (vertices (n,3) mm, faces (m,3)) stood on the bed with
    its direction `up` (3,) pointing up: rotated so, then lowered onto the bed (z = 0).
    For choosing an orientation: the one with the smallest area_mm2 or fraction."""
    v = np.asarray(vertices, dtype=np.float64) @ rotation_to_up(up).T
    v[:, 2] -= v[:, 2].min()
    return undercut_map(v, faces, 0.0)


@dataclass
class UpChoice:
    """--up auto's account: the chosen axis and every candidate's undercut area."""

    up: str
    undercut_mm2: dict          # {axis: undercut area mm² with that axis up (and --rotate's tilt after it)}
    surface_mm2: dict           # {axis: surface above the bed, mm²}

    def as_dict(self) -> dict:
        return {"chosen": self.up, "why": "least undercut area (mold surface the sheet cannot reach from above)",
                "text": self.text(),
                "candidates": {a: {"undercut_mm2": self.undercut_mm2[a], "surface_mm2": self.surface_mm2[a]}
                               for a in self.undercut_mm2}}

    def text(self) -> str:
        areas = ", ".join(f"{a} {v:.4g}" for a, v in self.undercut_mm2.items())
        return f"--up auto chose {self.up}: the least undercut area (mm²: {areas})"


def choose_up(mold, rotate_deg=(0.0, 0.0, 0.0)) -> UpChoice:
    """Of the six axes of the file (model_io.UP_AXES), the one that, turned up and then
    tilted by rotate_deg as load_mold places it, leaves the least undercut area; the
    first of UP_AXES on a tie (z before the others). `mold` is the file loaded with any
    up axis `mold.up` (its closed surface; the same solid in every orientation)."""
    tilt = rotation_xyz(rotate_deg)
    loaded = rotation_to_up(UP_AXES[mold.up])
    under, surface = {}, {}
    for axis, direction in UP_AXES.items():
        # the loaded frame's direction that ends up as +z: undercut is unchanged by a turn about z,
        # so undercut_with_up's shortest rotation stands for load_mold's
        up = loaded @ (tilt @ rotation_to_up(direction)).T @ np.array([0.0, 0.0, 1.0])
        m = undercut_with_up(mold.vertices, mold.faces, up)
        under[axis], surface[axis] = m.area_mm2, m.surface_mm2
    best = min(under, key=lambda a: (under[a], list(UP_AXES).index(a)))
    return UpChoice(up=best, undercut_mm2=under, surface_mm2=surface)
