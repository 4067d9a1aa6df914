"""Vents in the mold (thesis §4.4.3, Fig 4.11) and the vented, printable mold.

A vent is a fine hole (Ø1 mm) from the mold's surface along its inward
normal down to 3 mm depth, then a wide channel (Ø3 mm) running vertically
down through the mold's base, where the machine's perforated plate takes the
air away. Where that channel would break out through the visible surface
(an overhang, a thin wall) the vent is moved to the nearest point of the mold
where it does not, and the report says so.

The vents file (`--vents FILE.json`, written by `fabsim thermoform` as
`vents.json` and by the GUI's vent editor) is JSON:

    {"units": "mm",
     "vents": [{"position_mm": [x, y, z]}, ...]}

positions in the frame of the placed mold (the one `formed_sheet.ply` is in:
work-area centre at x = y = 0, bed at z = 0), each on the mold's surface
(within 0.5 mm). Other keys of an entry (`normal`, `source`, `moved_mm`, ...)
are informative and ignored on reading.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fabsim.sim.errors import InputError

ON_SURFACE_TOL_MM = 0.5


@dataclass
class Vent:
    position_mm: np.ndarray     # (3,) on the mold surface
    normal: np.ndarray          # (3,) outward unit normal there
    source: str                 # "air pocket <id>" | "vents file entry <i>"
    moved_mm: float = 0.0       # how far it was moved to make the channel drillable
    drillable: bool = True
    note: str = ""

    def as_dict(self) -> dict:
        return {"position_mm": [float(v) for v in self.position_mm], "normal": [float(v) for v in self.normal],
                "source": self.source, "moved_mm": float(self.moved_mm), "drillable": bool(self.drillable),
                "note": self.note}


@dataclass
class VentSizes:
    surface_diameter_mm: float = 1.0
    surface_depth_mm: float = 3.0
    channel_diameter_mm: float = 3.0


def _face_normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def surface_points(mold, bvh, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(closest point (k,3), outward normal (k,3), distance (k,)) on the mold for points (k,3)."""
    dist, face, _, cp = bvh.closest_points(np.ascontiguousarray(points, dtype=np.float64))
    normals = _face_normals(mold.vertices, mold.faces)[np.asarray(face)]
    return np.asarray(cp), normals, np.asarray(dist)


def channel_clear(bvh, p: np.ndarray, n: np.ndarray, sizes: VentSizes, base_z: float) -> tuple[bool, str]:
    """Whether the vent at p (normal n) can be drilled: the fine hole's axis
    stays inside the solid (near a concave corner its mouth may open onto both
    faces: it still vents), and the vertical channel's axis stays inside, at
    least a channel radius from any surface, down to the base."""
    r1, r2 = 0.5 * sizes.surface_diameter_mm, 0.5 * sizes.channel_diameter_mm
    d1 = sizes.surface_depth_mm
    t = np.linspace(r1 + 0.25, d1, max(4, int(d1 / 0.25)))
    fine = p[None, :] - t[:, None] * n[None, :]
    end = p - d1 * n
    if end[2] <= base_z + r1:
        return True, ""      # the fine hole itself reaches the base
    zs = np.arange(end[2], base_z + r2, -0.5)
    chan = np.c_[np.full(len(zs), end[0]), np.full(len(zs), end[1]), zs]
    sd_f = np.asarray(bvh.signed_distance(np.ascontiguousarray(fine)))
    if np.any(sd_f > 0.0):
        return False, "the fine hole leaves the solid (wall thinner than its depth)"
    if len(chan):
        sd_c = np.asarray(bvh.signed_distance(np.ascontiguousarray(chan)))
        # near its top the channel is still within r2 of the surface it starts under
        deep = zs < end[2] - r2
        if np.any(sd_c[deep] > -r2 * 0.9):
            return False, "the vertical channel would break out through the surface"
    return True, ""


def make_drillable(mold, bvh, vent: Vent, sizes: VentSizes, search_mm: float = 15.0) -> Vent:
    """Keep the vent if its channel is clear, else move it to the nearest point
    of the visible surface whose channel is, searching rings of points around it
    (in its tangent plane, projected back onto the mold) up to search_mm."""
    base_z = float(mold.vertices[:, 2].min())
    ok, why = channel_clear(bvh, vent.position_mm, vent.normal, sizes, base_z)
    if ok:
        return vent
    n = vent.normal / max(np.linalg.norm(vent.normal), 1e-300)
    t1 = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(n, t1)
    ang = np.linspace(0.0, 2 * np.pi, 24, endpoint=False)
    capped = np.asarray(mold.capped_faces, bool)
    for r in np.arange(0.5, search_mm + 1e-9, 0.5):
        ring = vent.position_mm + r * (np.cos(ang)[:, None] * t1 + np.sin(ang)[:, None] * t2)
        dist, face, _, cp = bvh.closest_points(np.ascontiguousarray(ring))
        cp, face = np.asarray(cp), np.asarray(face)
        order = np.argsort(np.linalg.norm(cp - vent.position_mm, axis=1))
        normals = _face_normals(mold.vertices, mold.faces)[face]
        for i in order:
            if capped[face[i]] or (normals[i][2] < -0.9 and cp[i][2] < base_z + 1e-6):
                continue  # not on the base the mold stands on
            if channel_clear(bvh, cp[i], normals[i], sizes, base_z)[0]:
                moved = float(np.linalg.norm(cp[i] - vent.position_mm))
                return Vent(cp[i].copy(), normals[i].copy(), vent.source, moved_mm=moved,
                            note=f"moved {moved:.1f} mm: at the pocket's point {why}")
    vent.drillable = False
    vent.note = f"{why}; no drillable point within {search_mm:g} mm: place this vent by hand"
    return vent


def vents_from_pockets(mold, bvh, leaves, sizes: VentSizes) -> list[Vent]:
    """One vent at the last-attached vertex of each surviving leaf (§4.4.3)."""
    if not leaves:
        return []
    pts = np.array([leaf.last_position for leaf in leaves])
    cp, nrm, _ = surface_points(mold, bvh, pts)
    return [make_drillable(mold, bvh, Vent(cp[i], nrm[i], f"air pocket {leaf.id}"), sizes)
            for i, leaf in enumerate(leaves)]


def read_vents_json(path: str | Path, mold, bvh) -> list[Vent]:
    """Vents from a user's file (format in the module docstring)."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise InputError(path, f"cannot read the vents file: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise InputError(path, f"not a UTF-8 text (JSON) vents file ({exc.reason} at byte {exc.start})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(path, f"malformed JSON at line {exc.lineno}, column {exc.colno}: {exc.msg}") from None
    if not isinstance(data, dict) or not isinstance(data.get("vents"), list):
        raise InputError(path, 'expected an object with a list "vents" of {"position_mm": [x, y, z]}')
    if data.get("units", "mm") != "mm":
        raise InputError(path, f'units must be "mm" (got {data.get("units")!r})')
    pts = []
    for i, e in enumerate(data["vents"]):
        p = e.get("position_mm") if isinstance(e, dict) else None
        try:
            q = np.asarray(p, dtype=np.float64)
        except (TypeError, ValueError):
            q = np.zeros(0)
        if q.shape != (3,) or not np.all(np.isfinite(q)):
            raise InputError(path, f"vent entry {i} (line {_line_of(text, i)}): position_mm must be three "
                                   f"finite numbers (got {p!r})")
        pts.append(q)
    if not pts:
        return []
    pts = np.array(pts)
    cp, nrm, dist = surface_points(mold, bvh, pts)
    for i in np.nonzero(dist > ON_SURFACE_TOL_MM)[0]:
        raise InputError(path, f"vent entry {i} (line {_line_of(text, int(i))}) at "
                               f"{np.array2string(pts[i], precision=2)} mm is {dist[i]:.2f} mm off the mold's "
                               f"surface (tolerance {ON_SURFACE_TOL_MM} mm; positions are in the placed mold's frame)")
    return [Vent(cp[i], nrm[i], f"vents file entry {i}") for i in range(len(pts))]


def _line_of(text: str, index: int) -> int:
    """Line of the index-th "position_mm" key in the file (for error messages)."""
    pos = -1
    for _ in range(index + 1):
        pos = text.find('"position_mm"', pos + 1)
        if pos < 0:
            return 0
    return text.count("\n", 0, pos) + 1


def vents_json(vents: list[Vent]) -> str:
    return json.dumps({"units": "mm", "vents": [v.as_dict() for v in vents]}, indent=2)


def vented_mold(mold, vents: list[Vent], sizes: VentSizes, segments: int = 24):
    """The mold with every drillable vent subtracted (manifold3d). Returns
    (vertices, faces, stats): stats has the volumes before/after and the
    vents' own volume inside the solid (cylinders, the overlap of the two
    parts of each vent counted once)."""
    from manifold3d import Manifold, Mesh

    solid = Manifold(Mesh(vert_properties=np.ascontiguousarray(mold.vertices, dtype=np.float32),
                          tri_verts=np.ascontiguousarray(mold.faces, dtype=np.uint32)))
    if solid.status().name != "NoError":
        raise InputError(None, f"the mold is not a valid solid for the vent Boolean ({solid.status().name})")
    base_z = float(mold.vertices[:, 2].min())
    r1, r2, d1 = 0.5 * sizes.surface_diameter_mm, 0.5 * sizes.channel_diameter_mm, sizes.surface_depth_mm
    cutters = []
    expected = 0.0
    for v in vents:
        if not v.drillable:
            continue
        p, n = np.asarray(v.position_mm, float), np.asarray(v.normal, float)
        # the fine hole starts 0.5 mm outside the surface so the cut is clean
        cutters.append(_cylinder(p + 0.5 * n, p - d1 * n, r1, segments))
        end = p - d1 * n
        cutters.append(_cylinder(end, np.array([end[0], end[1], base_z - 1.0]), r2, segments))
        expected += np.pi * r1 ** 2 * d1 + np.pi * r2 ** 2 * max(0.0, end[2] - base_z)
    vol0 = solid.volume()
    out = solid
    if cutters:
        out = solid - Manifold.batch_boolean(cutters, _union_op()) if len(cutters) > 1 else solid - cutters[0]
    mesh = out.to_mesh()
    stats = {"volume_mm3": float(vol0), "vented_volume_mm3": float(out.volume()),
             "vents_volume_estimate_mm3": float(expected), "vents_cut": int(len(cutters) // 2),
             "genus": int(out.genus())}
    return np.asarray(mesh.vert_properties)[:, :3].astype(np.float64), np.asarray(mesh.tri_verts, np.int64), stats


def _union_op():
    from manifold3d import OpType

    return OpType.Add


def _cylinder(a: np.ndarray, b: np.ndarray, r: float, segments: int):
    """A cylinder of radius r from point a to point b (manifold3d)."""
    from manifold3d import Manifold

    axis = b - a
    length = float(np.linalg.norm(axis))
    c = Manifold.cylinder(length, r, r, segments)       # along +z from the origin
    z = axis / length
    # rotation taking +z to the axis direction (Rodrigues)
    k = np.cross([0.0, 0.0, 1.0], z)
    s, cth = np.linalg.norm(k), float(z[2])
    if s < 1e-12:
        R = np.eye(3) if cth > 0 else np.diag([1.0, -1.0, -1.0])
    else:
        k = k / s
        K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        R = np.eye(3) + s * K + (1 - cth) * K @ K
    M = np.c_[R, a]
    return c.transform(M.tolist())
