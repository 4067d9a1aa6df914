"""Cutting a scan's open, ragged base flat: the plane cut and its height.

A photoscanned figure usually ends in an open base whose rim is ragged (its
boundary loop wanders 0..1 mm above the lowest point). The base cannot be
capped in plan view as it is, so the mold is cut by the horizontal plane just
above the rim and the flat cut outline is capped (model_io's cap). The cut
keeps what lies above the plane; faces crossing it are clipped, their UVs and
vertex colours interpolated along the cut edges, so the kept part's colour is
unchanged.

Heights are in mm above the mold's lowest point, z up (the placed mold).
The setting (`--base-cut`) is text: 'auto' (cut just above the rim when the
rim is within the lowest BASE_BAND_FRACTION of the height), 'off' (refuse
a base that is not flat), or a height in mm (cut there).
"""
from __future__ import annotations

import math

import numpy as np

from fabsim.sim.errors import InputError

BASE_CUT_AUTO = "auto"
BASE_CUT_OFF = "off"
# the base's holes must all lie in this lowest part of the model's height to be cut away
BASE_BAND_FRACTION = 0.05
# the auto cut lies this far above the highest point of the base's rim, so that
# no sliver of the rim's faces survives under the plane's round-off
BASE_CUT_MARGIN_MM = 0.1
# corners this close to the cut plane are moved onto it (clip_above)
CUT_SNAP_MM = 1e-4
BASE_CUT_HELP = ("an open, ragged base (its rim within the lowest {:g} % of the height) is cut flat and capped: "
                 "auto: just above its rim (+{:g} mm); MM: at that height above the lowest point; off: refuse "
                 "a base that is not flat ({{default}})").format(100 * BASE_BAND_FRACTION, BASE_CUT_MARGIN_MM)


def parse_base_cut(text: str) -> str:
    """--base-cut's text -> 'auto', 'off' or a positive height in mm as text ('1.2');
    InputError naming the option otherwise."""
    word = str(text).strip().lower()
    if word in (BASE_CUT_AUTO, BASE_CUT_OFF):
        return word
    try:
        height = float(word)
    except ValueError:
        height = math.nan
    if not (math.isfinite(height) and height > 0):
        raise InputError(None, f"--base-cut must be auto, off or a height in mm above 0 (got '{text}')")
    return f"{height:g}"


def cut_height(path, setting: str, rim_top_mm: float | None, height_mm: float) -> float | None:
    """Where to cut, mm above the lowest point, or None for no cut.

    setting     'auto', 'off' or a height in mm as text (parse_base_cut)
    rim_top_mm  the highest point of the base's holes above the lowest point, or
                None when there is no open base
    height_mm   the mold's height
    InputError when the cut would leave the base open or remove too much.
    """
    setting = parse_base_cut(setting)
    if setting == BASE_CUT_OFF:
        return None
    if setting == BASE_CUT_AUTO:
        if rim_top_mm is None:
            return None
        z = rim_top_mm + BASE_CUT_MARGIN_MM
        band = BASE_BAND_FRACTION * height_mm
        if z > band:
            anyway = (f"--base-cut {z:.2f} cuts there anyway" if z < 0.5 * height_mm else
                      "it is a hole, not a base: close the mesh")
            raise InputError(path, f"the open base's rim reaches {rim_top_mm:.2f} mm above the lowest point: a cut "
                                   f"at {z:.2f} mm would remove more than the lowest {100 * BASE_BAND_FRACTION:g} % "
                                   f"({band:.2f} mm) of the model; {anyway}")
        return z
    z = float(setting)
    if z >= height_mm:
        raise InputError(path, f"--base-cut {setting} mm is not below the model's top ({height_mm:.2f} mm)")
    if rim_top_mm is not None and z <= rim_top_mm:
        raise InputError(path, f"--base-cut {setting} mm leaves the base open: its rim reaches {rim_top_mm:.2f} mm "
                               "above the lowest point")
    return z


def clip_above(corners: np.ndarray, attributes: np.ndarray, z_cut: float,
               snap_mm: float = CUT_SNAP_MM) -> tuple[np.ndarray, np.ndarray]:
    """The part of a triangle soup above the plane z = z_cut.

    corners     (m,3,3) float64 mm, each face's corner positions (winding kept)
    attributes  (m,3,d) float64, per-corner values interpolated along the cut
                edges (UVs, colours); d may be 0
    Returns (corners (k,3,3), attributes (k,3,d)) of the kept faces: a face with
    one corner above becomes one triangle, with two a quad split in two, with the
    winding of the face. A corner on the plane counts as below, so the cut
    outline is made of points exactly on it. A cut point is interpolated from the
    kept end of its edge, so both faces sharing that edge get the same point.
    Corners within snap_mm of the plane are put on it first: a vertex just above it
    would leave cut points a hair from each other, slivers the cap cannot triangulate.
    """
    corners = corners.copy()
    near = np.abs(corners[:, :, 2] - z_cut) < snap_mm
    corners[:, :, 2][near] = z_cut
    above = corners[:, :, 2] > z_cut
    n_above = above.sum(axis=1)
    keep = ([corners[n_above == 3]], [attributes[n_above == 3]])
    for count in (1, 2):
        sel = np.flatnonzero(n_above == count)
        if not len(sel):
            continue
        p, a, up = corners[sel], attributes[sel], above[sel]
        # roll each face so that its corners above come first (cyclic: the winding is kept)
        first = np.argmax(up, axis=1) if count == 1 else (np.argmin(up, axis=1) + 1) % 3
        order = (first[:, None] + np.arange(3)[None, :]) % 3
        p = np.take_along_axis(p, order[:, :, None], axis=1)
        a = np.take_along_axis(a, order[:, :, None], axis=1)

        def cut(i: int, j: int):
            """Points where edge (kept corner i, dropped corner j) meets the plane."""
            t = ((p[:, i, 2] - z_cut) / (p[:, i, 2] - p[:, j, 2]))[:, None]
            q = p[:, i] + t * (p[:, j] - p[:, i])
            q[:, 2] = z_cut
            return q, a[:, i] + t * (a[:, j] - a[:, i])

        if count == 1:
            (q1, b1), (q2, b2) = cut(0, 1), cut(0, 2)
            keep[0].append(np.stack([p[:, 0], q1, q2], axis=1))
            keep[1].append(np.stack([a[:, 0], b1, b2], axis=1))
        else:
            (q12, b12), (q02, b02) = cut(1, 2), cut(0, 2)
            keep[0].extend([np.stack([p[:, 0], p[:, 1], q12], axis=1), np.stack([p[:, 0], q12, q02], axis=1)])
            keep[1].extend([np.stack([a[:, 0], a[:, 1], b12], axis=1), np.stack([a[:, 0], b12, b02], axis=1)])
    return np.concatenate(keep[0]), np.concatenate(keep[1])
