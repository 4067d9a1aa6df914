"""Vents in the mold (thesis §4.4.3, Fig 4.11) and the vented, printable mold.

A vent is a fine hole (Ø1 mm) from the mold's surface along its inward
normal down to 3 mm depth, then a wide channel (Ø3 mm) running down through
the mold's base, where the machine's perforated plate takes the air away:
vertically (the thesis), or, where that would break out through the visible
surface (an overhang: a chin, a tail, a ring's outer flank), with one bend: a
straight leg inside the solid to a column that runs clear to the base
(sim/thermoforming/vent_channels.py; `channel_mm` in the report). Where no
channel is clear from the pocket's own point, the vent moves to the nearest
point under the same pocket (where the sheet over that pocket lies at its
end) that has one; a vent moved off its pocket would vent nothing. With no
such point it is left undrilled and the report says where and why.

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
from fabsim.sim.files import read_input_text
from fabsim.sim.thermoforming.vent_channels import ChannelRouter

ON_SURFACE_TOL_MM = 0.5


@dataclass
class Vent:
    position_mm: np.ndarray     # (3,) on the mold surface
    normal: np.ndarray          # (3,) outward unit normal there
    source: str                 # "air pocket <id>" | "vents file entry <i>"
    moved_mm: float = 0.0       # how far it was moved to make the channel drillable
    drillable: bool = True
    note: str = ""
    # (k,3) mm the wide channel's axis from the fine hole's end to the base (k = 2 vertical,
    # 3 with a bend); None: vertical below the fine hole's end
    channel_mm: np.ndarray | None = None

    @property
    def worth_a_warning(self) -> bool:
        """Moved, undrilled, or drilled as the user placed it through a surface; a
        bent channel alone is noted in the vents file, not warned about."""
        return bool(self.note) and (not self.drillable or self.moved_mm > 0 or self.channel_mm is None)

    def as_dict(self) -> dict:
        return {"position_mm": [float(v) for v in self.position_mm], "normal": [float(v) for v in self.normal],
                "source": self.source, "moved_mm": float(self.moved_mm), "drillable": bool(self.drillable),
                "note": self.note,
                "channel_mm": None if self.channel_mm is None else np.asarray(self.channel_mm, float).tolist()}


@dataclass
class VentSizes:
    surface_diameter_mm: float = 1.0
    surface_depth_mm: float = 3.0
    channel_diameter_mm: float = 3.0


def format_mm(p) -> str:
    """A point for a message: "(x, y, z)" in mm, 0.1 mm."""
    return "(" + ", ".join(f"{float(c):.1f}" for c in p) + ")"


def _face_normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def surface_points(mold, bvh, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(closest point (k,3), outward normal (k,3), distance (k,)) on the mold for points (k,3)."""
    dist, face, _, cp = bvh.closest_points(np.ascontiguousarray(points, dtype=np.float64))
    normals = _face_normals(mold.vertices, mold.faces)[np.asarray(face)]
    return np.asarray(cp), normals, np.asarray(dist)


def fine_hole_clear(bvh, p: np.ndarray, n: np.ndarray, sizes: VentSizes) -> bool:
    """Whether the fine hole's axis from p along -n stays inside the solid (near a
    concave corner its mouth may open onto both faces: it still vents)."""
    r1, d1 = 0.5 * sizes.surface_diameter_mm, sizes.surface_depth_mm
    t = np.linspace(r1 + 0.25, d1, max(4, int(d1 / 0.25)))
    fine = p[None, :] - t[:, None] * n[None, :]
    return not np.any(np.asarray(bvh.signed_distance(np.ascontiguousarray(fine))) > 0.0)


def drill(bvh, router: ChannelRouter, p: np.ndarray, n: np.ndarray, sizes: VentSizes) -> tuple[np.ndarray | None, str]:
    """(the wide channel's axis (k,3) mm, "") for a vent at p (normal n), or (None, why not)."""
    if not fine_hole_clear(bvh, p, n, sizes):
        return None, "the fine hole leaves the solid (wall thinner than its depth)"
    end = p - sizes.surface_depth_mm * n
    if end[2] <= router.base_z + 0.5 * sizes.surface_diameter_mm:
        return np.array([end, end]), ""     # the fine hole itself reaches the base
    chan = router.route(end)
    if chan is None:
        return None, ("no channel runs clear inside the solid to the base (vertically or with one bend "
                      "within 30 mm)")
    return chan, ""


def make_drillable(mold, bvh, vent: Vent, sizes: VentSizes, router: ChannelRouter | None = None,
                   footprint: np.ndarray | None = None, max_tries: int = 200) -> Vent:
    """Give the vent a clear channel; if its own point has none, move it to the
    nearest of `footprint` ((k,3) mm points on the mold under the same pocket)
    that has one; if none has, mark it undrillable with the reason."""
    router = router or ChannelRouter(bvh, mold.vertices, 0.5 * sizes.channel_diameter_mm)
    chan, why = drill(bvh, router, vent.position_mm, vent.normal, sizes)
    if chan is not None:
        vent.channel_mm = chan
        if len(chan) == 3:
            vent.note = f"channel bent {np.linalg.norm(chan[1] - chan[0]):.1f} mm sideways: straight down it would " \
                        "break out through the surface"
        return vent
    if footprint is not None and len(footprint):
        cp, nrm, _ = surface_points(mold, bvh, footprint)
        base_z = router.base_z
        dist = np.linalg.norm(cp - vent.position_mm, axis=1)
        tried = 0
        for i in np.argsort(dist):
            if dist[i] < 0.25 or (nrm[i][2] < -0.9 and cp[i][2] < base_z + 1e-6):
                continue  # the point already tried, or the base the mold stands on
            tried += 1
            if tried > max_tries:
                break
            c, _ = drill(bvh, router, cp[i], nrm[i], sizes)
            if c is not None:
                return Vent(cp[i].copy(), nrm[i].copy(), vent.source, moved_mm=float(dist[i]), channel_mm=c,
                            note=f"moved {dist[i]:.1f} mm within its pocket: at the pocket's point {why}")
    vent.drillable = False
    vent.note = (f"at {format_mm(vent.position_mm)} mm {why}, "
                 "nor at any point under the same pocket: place this vent by hand")
    return vent


def vents_from_pockets(mold, bvh, leaves, sizes: VentSizes, volumes_mm3: list[float] | None = None) -> list[Vent]:
    """One vent at the last-attached vertex of each surviving leaf (§4.4.3),
    moved within the leaf's region when its channel is not clear there.
    volumes_mm3: the air each leaf holds (for the vent's source; default its swept volume)."""
    if not leaves:
        return []
    pts = np.array([leaf.last_position for leaf in leaves])
    cp, nrm, _ = surface_points(mold, bvh, pts)
    router = ChannelRouter(bvh, mold.vertices, 0.5 * sizes.channel_diameter_mm)
    vols = volumes_mm3 if volumes_mm3 is not None else [leaf.volume_with_pruned_mm3 for leaf in leaves]
    return [make_drillable(mold, bvh, Vent(cp[i], nrm[i], f"air pocket {leaf.id}, {vols[i]:.1f} mm³"), sizes,
                           router, leaf.region_positions)
            for i, leaf in enumerate(leaves)]


def read_vents_json(path: str | Path, mold, bvh, sizes: VentSizes | None = None) -> list[Vent]:
    """Vents from a user's file (format in the module docstring), each with its channel routed."""
    path = Path(path)
    text = read_input_text(path, "vents file")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(path, f"malformed JSON at line {exc.lineno}, column {exc.colno}: {exc.msg}") from None
    except RecursionError:
        raise InputError(path, "malformed JSON: nested too deeply") from None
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
    sizes = sizes or VentSizes()
    router = ChannelRouter(bvh, mold.vertices, 0.5 * sizes.channel_diameter_mm)
    vents = []
    for i in range(len(pts)):
        v = Vent(cp[i], nrm[i], f"vents file entry {i}")
        chan, why = drill(bvh, router, cp[i], nrm[i], sizes)
        v.channel_mm = chan
        if chan is None:  # the user's choice stands: drilled straight down, as placed
            v.note = f"{why}: drilled straight down as placed, check the mold"
        vents.append(v)
    return vents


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
    parts of each vent counted once; not taken off: the elbow's overlap at a
    bend, and two vents' channels dropping down neighbouring columns, as
    under Bob's chin, where the drop is ~0.89 of the estimate)."""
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
        expected += np.pi * r1 ** 2 * d1
        end = p - d1 * n
        chan = v.channel_mm if v.channel_mm is not None else np.array([end, [end[0], end[1], base_z]])
        chan = np.asarray(chan, float).copy()
        chan[-1, 2] = base_z - 1.0                      # out through the base
        legs = np.linalg.norm(np.diff(chan, axis=0), axis=1)
        for k in np.nonzero(legs > 1e-9)[0]:
            cutters.append(_cylinder(chan[k], chan[k + 1], r2, segments))
        expected += np.pi * r2 ** 2 * max(0.0, legs.sum() - 1.0)   # the last millimetre is below the base
        for elbow in chan[1:-1]:                        # a round elbow where the channel bends
            cutters.append(Manifold.sphere(r2, segments).translate(elbow.tolist()))
    vol0 = solid.volume()
    out = solid
    if cutters:
        out = solid - Manifold.batch_boolean(cutters, _union_op()) if len(cutters) > 1 else solid - cutters[0]
    mesh = out.to_mesh()
    stats = {"volume_mm3": float(vol0), "vented_volume_mm3": float(out.volume()),
             "vents_volume_estimate_mm3": float(expected), "vents_cut": int(sum(v.drillable for v in vents)),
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
