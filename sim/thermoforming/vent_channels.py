"""The wide channel of a vent, from the fine hole's end down to the mold's base (thesis §4.4.3, Fig 4.11).

The thesis drills it vertically down and lets the user move a vent whose
channel would break out through the surface ("在以后的工作中，也许这一步也可以
自动来完成"). Under an overhang (a chin, a tail, the outer flank of a ring)
the vertical line from the fine hole's end leaves the solid through the
underside, yet the solid beside it has room for a channel. So the channel may
bend once: a straight leg from the fine hole's end to the top of a clear
column, then down that column to the base. It stays inside the solid, at
least 0.9 channel radii from its surface, the whole way (a Ø3 mm void a 3D
printer bridges without support).

`ChannelRouter(bvh, vertices, radius).route(end)`: the channel's polyline
from the fine hole's end (the vertical one when it is clear, else the
shortest bent one), or None; the clear columns (`ClearColumns`, on an xy grid)
are computed once per mold, when a vertical channel first fails.

Units: mm.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fabsim import _core

CLEARANCE = 0.9          # of the channel radius: how close to the surface its axis may pass
SAMPLE_MM = 0.5          # spacing of the clearance samples along an axis
MAX_LEG_MM = 30.0        # longest bent leg considered
LEG_BATCH = 64           # legs tested per signed-distance query


@dataclass
class ClearColumns:
    """Vertical channels that run clear to the base, on a grid of xy cells.

    xy (k,2) mm cell centres of the columns that reach the base clear at all;
    top_z (k,) mm the highest z from which the column below is clear; base_z mm."""

    xy: np.ndarray
    top_z: np.ndarray
    base_z: float

    @classmethod
    def of(cls, bvh, vertices: np.ndarray, radius_mm: float, cell_mm: float = 1.0) -> "ClearColumns":
        """Signed distances on a grid over the mold's box (core/geometry/signed_distance_grid):
        a column is clear from z down when every sample below z, from a channel
        radius above the base, is inside by CLEARANCE radii."""
        lo, hi = vertices.min(axis=0), vertices.max(axis=0)
        base_z = float(lo[2])
        origin = np.array([lo[0], lo[1], base_z + radius_mm])
        dims = np.maximum(2, np.ceil((hi - origin) / cell_mm).astype(int) + 1)
        sd = np.asarray(_core.build_sdf_grid(bvh, origin, cell_mm, tuple(int(d) for d in dims)))  # (nz, ny, nx)
        clear = sd < -CLEARANCE * radius_mm
        run = np.cumprod(clear, axis=0).astype(bool)         # clear from the bottom sample up to here
        height = run.sum(axis=0)                              # (ny, nx) clear samples from the bottom
        j, i = np.nonzero(height > 0)
        xy = origin[:2] + cell_mm * np.c_[i, j]
        top = origin[2] + cell_mm * (height[j, i] - 1)
        return cls(xy=xy.astype(np.float64), top_z=top.astype(np.float64), base_z=base_z)


def _leg_clear(bvh, a: np.ndarray, b: np.ndarray, radius_mm: float) -> np.ndarray:
    """(k,) bool: whether each leg a[i] -> b[i] ((k,3) mm) keeps its axis CLEARANCE
    radii inside the solid, past its first radius (where it leaves the fine
    hole's end, which lies only the fine hole's depth under the surface)."""
    length = np.linalg.norm(b - a, axis=1)
    s = np.arange(radius_mm, max(float(length.max()), radius_mm) + SAMPLE_MM, SAMPLE_MM)
    t = s[None, :] / np.maximum(length[:, None], 1e-12)
    valid = t <= 1.0
    pts = a[:, None, :] + np.minimum(t, 1.0)[..., None] * (b - a)[:, None, :]
    sd = np.asarray(bvh.signed_distance(np.ascontiguousarray(pts.reshape(-1, 3)))).reshape(t.shape)
    return ~np.any(valid & (sd > -CLEARANCE * radius_mm), axis=1)


def vertical_clear(bvh, end: np.ndarray, base_z: float, radius_mm: float) -> bool:
    """Whether the vertical channel from the fine hole's end down to the base is clear."""
    if end[2] <= base_z + radius_mm:
        return True
    bottom = np.array([[end[0], end[1], base_z + radius_mm]])
    return bool(_leg_clear(bvh, end[None, :], bottom, radius_mm)[0])


class ChannelRouter:
    """Routes the wide channels of one mold; its clear columns are computed on first need."""

    def __init__(self, bvh, vertices: np.ndarray, radius_mm: float):
        self.bvh, self.vertices, self.radius_mm = bvh, vertices, float(radius_mm)
        self.base_z = float(vertices[:, 2].min())
        self._columns: ClearColumns | None = None

    @property
    def columns(self) -> ClearColumns:
        if self._columns is None:
            self._columns = ClearColumns.of(self.bvh, self.vertices, self.radius_mm)
        return self._columns

    def route(self, end: np.ndarray) -> np.ndarray | None:
        """The wide channel's axis from the fine hole's end `end` (3,) mm to the base:
        (2,3) the vertical one when clear, else (3,3) end -> the top of the nearest
        clear column the straight leg reaches clear (never above `end`: the leg runs
        level or down) -> the column's foot. None when no leg within MAX_LEG_MM is clear."""
        r, base_z = self.radius_mm, self.base_z
        if vertical_clear(self.bvh, end, base_z, r):
            return np.array([end, [end[0], end[1], base_z]])
        cols = self.columns
        if len(cols.xy) == 0:
            return None
        q = np.c_[cols.xy, np.minimum(cols.top_z, end[2])]
        length = np.linalg.norm(q - end, axis=1)
        order = np.argsort(length)
        order = order[length[order] <= MAX_LEG_MM]
        for k in range(0, len(order), LEG_BATCH):
            idx = order[k:k + LEG_BATCH]
            foot = np.c_[q[idx, :2], np.full(len(idx), base_z + r)]
            # the columns were sampled on a coarser grid: the drop is checked at the legs' spacing too
            ok = _leg_clear(self.bvh, np.repeat(end[None, :], len(idx), axis=0), q[idx], r)
            ok &= _leg_clear(self.bvh, q[idx], foot, r) | (q[idx, 2] <= base_z + r)
            if ok.any():
                best = q[idx[int(np.argmax(ok))]]
                return np.array([end, best, [best[0], best[1], base_z]])
        return None
