"""Air pockets under the sheet during the vacuum phase (thesis §4.4).

Detection (§4.4.1): the sheet's weak dual graph has a node per triangle and an
edge per shared mesh edge; an edge whose two vertices are attached to the mold
is removed (air cannot pass under it). A connected component of triangles that
holds unattached vertices and cannot reach the pump is a pocket. The air
reaches the pump through the perforated bed (thesis §4.5.2: the locating plate's
holes are the vents of the machine), so a component that touches the clamped
rim, or has a vertex over the bed (the bed nearer than the mold: a free vertex
above it or a rim vertex attached to it), is open.
Vents (`vents`, positions on the mold) open the component lying over them.

The air-pocket forest (§4.4.2): a root when a pocket appears, children when it
splits, a leaf when it closes (all its vertices attached) or when the run ends
with it still open. A node's volume is the closed mesh between its region at
its start and at its end: the volume its triangles swept (each triangle's prism
between the two positions, side walls cancelling inside the region and vanishing
on its attached rim). Leaves under the threshold are pruned recursively into
their parent; a tree whose root stays under it is deleted. A vent goes at the
last-attached vertex of each surviving leaf (§4.4.3).

Trapped air (`trapped_air`, the vented second pass and `--no-vents`): the air
of a pocket, sealed at the chamber pressure of that moment, is compressed
isothermally (p V = const) as the sheet moves in; the sheet over it feels
only p_atm − p_pocket. The thesis' own detection pass assumes every free point
sees the full pressure difference (§4.4, first paragraph); that is the default
first pass here too.

Units: mm, mm³, Pa. Steps are the former's step indices.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from fabsim import _core

P_ATM_PA = 101325.0


@dataclass
class PocketNode:
    """One node of the air-pocket forest."""

    id: int
    parent: int | None
    start_step: int
    faces: np.ndarray                   # triangle ids of its region at its start
    x_start: np.ndarray                 # (n,3) sheet positions at its start
    start_pressure_pa: float            # chamber pressure difference when it appeared
    children: list[int] = field(default_factory=list)
    end_step: int | None = None
    end_reason: str | None = None       # closed | split | end_of_run
    volume_mm3: float = 0.0             # swept between start and end (own, before pruning)
    last_vertex: int | None = None      # last-attached vertex of the region (leaves)
    last_position: np.ndarray | None = None
    # (k,3) mm its region's unclamped vertices where they are at its end: over (or on) the part
    # of the mold the pocket covers, where a vent moved off last_position still vents it
    region_positions: np.ndarray | None = None
    pruned: bool = False
    volume_with_pruned_mm3: float = 0.0
    # trapped air (second pass): absolute air pressure and gap volume at the start
    air_pa: float = 0.0
    gap_mm3: float = 0.0
    fold_fraction: float = 0.0          # share of its triangles turned over in a fold at its start

    def as_dict(self) -> dict:
        return {"id": self.id, "parent": self.parent, "children": list(self.children),
                "start_step": self.start_step, "end_step": self.end_step, "end_reason": self.end_reason,
                "triangles": int(len(self.faces)), "volume_mm3": float(self.volume_mm3),
                "volume_with_pruned_mm3": float(self.volume_with_pruned_mm3), "pruned": bool(self.pruned),
                "start_pressure_pa": float(self.start_pressure_pa), "fold_fraction": float(self.fold_fraction),
                "last_vertex": None if self.last_vertex is None else int(self.last_vertex),
                "last_position_mm": None if self.last_position is None else [float(v) for v in self.last_position]}


def swept_volume(faces: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Signed volume (mm³) swept by the triangles `faces` (k,3) moving from
    positions a to b ((n,3) each): each triangle's closed prism, side walls
    split so shared ones cancel (the construction of the pressure potential,
    core/sheet/quasistatic_forming_step.cpp). Negative when they move against their normals."""
    if len(faces) == 0:
        return 0.0
    return float(_core.swept_volume(np.ascontiguousarray(faces, dtype=np.int32),
                                    np.ascontiguousarray(a, dtype=np.float64),
                                    np.ascontiguousarray(b, dtype=np.float64)))


class AirPocketForest:
    """Tracks pockets step by step on one sheet (faces fixed, positions evolve).

    faces (m,3) int; rim (n,) bool clamped vertices; over_bed(points (k,3)) ->
    (k,) bool, True where the bed is nearer than the mold; gap(points) -> (k,)
    distance to the mold minus the contact offset (for the trapped-air volume);
    vents (v,3) mm positions on the mold that open the pocket over them (any
    pocket with a sheet vertex within vent_reach_mm of the vent: about one edge
    plus the sheet's offset)."""

    def __init__(self, faces: np.ndarray, rim: np.ndarray, over_bed: Callable[[np.ndarray], np.ndarray],
                 gap: Callable[[np.ndarray], np.ndarray] | None = None, vents: np.ndarray | None = None,
                 trapped_air: bool = False, vent_reach_mm: float = 2.0):
        self.faces = np.asarray(faces, dtype=np.int64)
        self.n = int(rim.shape[0])
        self.m = len(self.faces)
        self.rim = np.asarray(rim, bool)
        self.over_bed = over_bed
        self.gap = gap
        self.vents = np.zeros((0, 3)) if vents is None else np.asarray(vents, dtype=np.float64).reshape(-1, 3)
        self.trapped_air = trapped_air
        self.vent_reach_mm = float(vent_reach_mm)
        # interior edges and their two triangles; triangles on the clamped rim
        e = np.sort(np.concatenate([self.faces[:, [0, 1]], self.faces[:, [1, 2]], self.faces[:, [2, 0]]]), axis=1)
        tri = np.tile(np.arange(self.m), 3)
        order = np.lexsort((e[:, 1], e[:, 0]))
        e, tri = e[order], tri[order]
        same = np.all(e[1:] == e[:-1], axis=1)
        k = np.nonzero(same)[0]
        self.edges = e[k]
        self.edge_faces = np.c_[tri[k], tri[k + 1]]
        self.rim_faces = self.rim[self.faces].any(axis=1)
        corner_v = self.faces.ravel()
        self._vf_order = np.argsort(corner_v, kind="stable")
        self._vf_start = np.searchsorted(corner_v[self._vf_order], np.arange(self.n + 1))
        self.nodes: list[PocketNode] = []
        self.face_node = np.full(self.m, -1, np.int64)  # node id of each triangle's current pocket
        self.steps_tracked = 0
        self.max_pockets = 0
        self.time_s = 0.0   # spent in update/finish: what leaving the tracking out saves

    def vertex_faces(self, v: int) -> np.ndarray:
        """Triangles around vertex v."""
        return self._vf_order[self._vf_start[v]:self._vf_start[v + 1]] // 3

    # ---- detection ---------------------------------------------------------
    def components(self, x: np.ndarray, attached: np.ndarray) -> list[np.ndarray]:
        """Triangle sets of the pockets now (sealed components with free vertices)."""
        keep = ~(attached[self.edges[:, 0]] & attached[self.edges[:, 1]])
        ef = self.edge_faces[keep]
        g = coo_matrix((np.ones(len(ef)), (ef[:, 0], ef[:, 1])), shape=(self.m, self.m))
        ncomp, label = connected_components(g, directed=False)
        free_v = ~attached & ~self.rim
        has_free = np.zeros(ncomp, bool)
        np.logical_or.at(has_free, label, free_v[self.faces].any(axis=1))
        open_ = np.zeros(ncomp, bool)
        np.logical_or.at(open_, label, self.rim_faces)
        cand = np.nonzero(has_free & ~open_)[0]
        if len(cand) == 0:
            return []
        # the bed is perforated outside the mold: a component that reaches it
        # (a free vertex over it, or its rim attached to it) vents through it
        in_cand = np.isin(label, cand)
        cv = np.unique(self.faces[in_cand])
        bed = np.zeros(self.n, bool)
        bed[cv] = self.over_bed(x[cv])
        face_bed = bed[self.faces].any(axis=1)
        np.logical_or.at(open_, label, face_bed)
        if len(self.vents):
            # a vent opens the components whose sheet lies over it: those with a
            # vertex within one edge (plus the sheet's offset) of the vent
            for q in self.vents:
                d2 = ((x - q) ** 2).sum(axis=1)
                near = np.nonzero(d2 <= self.vent_reach_mm ** 2)[0]
                if len(near) == 0:
                    near = [int(np.argmin(d2))]
                for v in near:
                    open_[label[self.vertex_faces(int(v))]] = True
        cand = np.nonzero(has_free & ~open_)[0]
        order = np.argsort(label, kind="stable")
        bounds = np.searchsorted(label[order], np.arange(ncomp + 1))
        return [order[bounds[c]:bounds[c + 1]] for c in cand]

    # ---- tracking -----------------------------------------------------------
    def update(self, step: int, x: np.ndarray, attached: np.ndarray, attach_step: np.ndarray,
               pressure_pa: float, folded: np.ndarray | None = None) -> None:
        """Record the pockets after a vacuum step. folded (m,) bool: triangles
        turned over in a fold now (sheet_forming.SheetFormer._fold_faces)."""
        t0 = time.perf_counter()
        try:
            self._update(step, x, attached, attach_step, pressure_pa, folded)
        finally:
            self.time_s += time.perf_counter() - t0

    def _update(self, step, x, attached, attach_step, pressure_pa, folded) -> None:
        self.steps_tracked += 1
        comps = self.components(x, attached)
        self.max_pockets = max(self.max_pockets, len(comps))
        new_face_node = np.full(self.m, -1, np.int64)
        # which previous node each component comes from
        by_prev: dict[int, list[np.ndarray]] = {}
        fresh: list[np.ndarray] = []
        for c in comps:
            prev = self.face_node[c]
            prev = prev[prev >= 0]
            if len(prev) == 0:
                fresh.append(c)
            else:
                by_prev.setdefault(int(np.bincount(prev).argmax()), []).append(c)
        live = set(np.unique(self.face_node[self.face_node >= 0]).tolist())
        for nid in live:
            node = self.nodes[nid]
            kids = by_prev.get(nid, [])
            if len(kids) == 1:
                new_face_node[kids[0]] = nid
            elif len(kids) == 0:
                self._end(node, step, x, attached, attach_step, "closed")
            else:
                self._end(node, step, x, attached, attach_step, "split")
                for c in kids:
                    child = self._new(step, c, x, attached, pressure_pa, folded, parent=node)
                    new_face_node[c] = child.id
        for c in fresh:
            node = self._new(step, c, x, attached, pressure_pa, folded, parent=None)
            new_face_node[c] = node.id
        self.face_node = new_face_node

    def finish(self, step: int, x: np.ndarray, attached: np.ndarray, attach_step: np.ndarray) -> None:
        t0 = time.perf_counter()
        for nid in np.unique(self.face_node[self.face_node >= 0]):
            self._end(self.nodes[int(nid)], step, x, attached, attach_step, "end_of_run")
        self.face_node[:] = -1
        self.time_s += time.perf_counter() - t0

    def _new(self, step, faces, x, attached, pressure_pa, folded, parent: PocketNode | None) -> PocketNode:
        node = PocketNode(id=len(self.nodes), parent=None if parent is None else parent.id, start_step=step,
                          faces=np.asarray(faces), x_start=x.copy(), start_pressure_pa=float(pressure_pa))
        if self.trapped_air:
            # sealed at the chamber pressure now (a child keeps its parent's air)
            node.air_pa = self.air_pressure(parent, x) if parent is not None else P_ATM_PA - pressure_pa
            node.gap_mm3 = self.gap_volume(node, x, attached)
        if folded is not None:
            node.fold_fraction = float(folded[node.faces].mean())
        if parent is not None:
            parent.children.append(node.id)
        self.nodes.append(node)
        return node

    def _end(self, node: PocketNode, step, x, attached, attach_step, reason: str) -> None:
        node.end_step = step
        node.end_reason = reason
        node.volume_mm3 = abs(swept_volume(self.faces[node.faces], node.x_start, x))
        verts = np.unique(self.faces[node.faces])
        verts = verts[~self.rim[verts]]
        node.region_positions = x[verts].copy()
        if reason == "closed" or not (~attached[verts]).any():
            # the last to attach; among those of the same step, the one that travelled furthest
            last = attach_step[verts]
            cand = verts[last == last.max()]
        else:
            # still open: where the air is thickest
            cand = verts[~attached[verts]]
            if self.gap is not None:
                v = int(cand[np.argmax(self.gap(x[cand]))])
                node.last_vertex, node.last_position = v, x[v].copy()
                return
        travel = np.linalg.norm(x[cand] - node.x_start[cand], axis=1)
        v = int(cand[np.argmax(travel)])
        node.last_vertex = v
        node.last_position = x[v].copy()

    # ---- trapped air ----------------------------------------------------------
    def gap_volume(self, node: PocketNode, x: np.ndarray, attached: np.ndarray) -> float:
        """Air volume under a pocket's region: gap to the mold times the one-ring area."""
        if self.gap is None:
            return 0.0
        f = self.faces[node.faces]
        a = 0.5 * np.linalg.norm(np.cross(x[f[:, 1]] - x[f[:, 0]], x[f[:, 2]] - x[f[:, 0]]), axis=1)
        va = np.zeros(self.n)
        for c in range(3):
            np.add.at(va, f[:, c], a / 3.0)
        verts = np.unique(f)
        g = np.maximum(self.gap(x[verts]), 0.0)
        return float((g * va[verts]).sum())

    def air_pressure(self, node: PocketNode, x: np.ndarray) -> float:
        """Absolute air pressure in a live pocket now (isothermal compression)."""
        # the sheet's normals face away from the mold: moving in sweeps a negative volume
        v = node.gap_mm3 + swept_volume(self.faces[node.faces], node.x_start, x)
        v = max(v, 1e-3 * max(node.gap_mm3, 1e-9))
        return node.air_pa * node.gap_mm3 / v if node.gap_mm3 > 0 else P_ATM_PA

    def pressure_weight(self, x: np.ndarray, pressure_pa: float) -> np.ndarray | None:
        """(m,) the share of the chamber's pressure difference each triangle feels:
        1 outside pockets, (p_atm - p_pocket)/Δp over a sealed pocket. None: all 1."""
        if not self.trapped_air or pressure_pa <= 0 or not (self.face_node >= 0).any():
            return None
        w = np.ones(self.m)
        for nid in np.unique(self.face_node[self.face_node >= 0]):
            node = self.nodes[int(nid)]
            w[self.face_node == nid] = np.clip((P_ATM_PA - self.air_pressure(node, x)) / pressure_pa, 0.0, 1.0)
        return w

    def trapped_air_volumes(self, x: np.ndarray, attached: np.ndarray) -> dict[int, float]:
        """Live pocket id -> air volume under it now (mm³)."""
        return {int(nid): self.gap_volume(self.nodes[int(nid)], x, attached)
                for nid in np.unique(self.face_node[self.face_node >= 0])}

    # ---- pruning and vents -----------------------------------------------------
    def prune(self, threshold_mm3: float) -> None:
        """Leaves under the threshold fold into their parent, recursively; a root
        that stays under it is deleted (§4.4.2)."""
        for n in self.nodes:
            n.volume_with_pruned_mm3 = n.volume_mm3
            n.pruned = False

        def visit(n: PocketNode) -> None:
            for c in n.children:
                visit(self.nodes[c])
            latest = -1
            for c in (self.nodes[k] for k in n.children):
                if c.pruned or self._live_children(c):
                    continue
                if c.volume_with_pruned_mm3 < threshold_mm3:
                    c.pruned = True
                    n.volume_with_pruned_mm3 += c.volume_with_pruned_mm3
                    # n may become a leaf: its vent goes where its air left last
                    if (c.end_step or 0) > latest:
                        latest = c.end_step or 0
                        n.last_vertex, n.last_position = c.last_vertex, c.last_position
            if n.parent is None and not self._live_children(n) and n.volume_with_pruned_mm3 < threshold_mm3:
                n.pruned = True

        for n in self.nodes:
            if n.parent is None:
                visit(n)

    def _live_children(self, n: PocketNode) -> list[int]:
        return [c for c in n.children if not self.nodes[c].pruned]

    def surviving_leaves(self) -> list[PocketNode]:
        return [n for n in self.nodes if not n.pruned and not self._live_children(n)]

    def as_dict(self) -> dict:
        return {"nodes": [n.as_dict() for n in self.nodes],
                "roots": [n.id for n in self.nodes if n.parent is None],
                "surviving_leaves": [n.id for n in self.surviving_leaves()],
                "max_simultaneous_pockets": int(self.max_pockets), "steps_tracked": int(self.steps_tracked)}


def mold_depressions(vertices: np.ndarray, faces: np.ndarray, work_area_mm: float, bed_z: float = 0.0,
                     cell_mm: float = 0.5, min_depth_mm: float = 0.05) -> dict:
    """Depressions of the mold's top surface seen from above (core/sheet/mold_depressions.cpp):
    where water poured on the mold would stand. The sheet comes from above onto a
    perforated bed, so these are the only places it can seal air in. Returns
    `count`, `max_depth_mm`, `volumes_mm3` (largest first) of the connected
    regions deeper than min_depth_mm, and the grid's `cell_mm`."""
    from scipy.ndimage import label as nd_label

    t0 = time.perf_counter()
    half = 0.5 * float(work_area_mm)
    n = int(np.ceil(2 * half / cell_mm))
    H = np.asarray(_core.mold_height_map(np.ascontiguousarray(vertices, dtype=np.float64),
                                         np.ascontiguousarray(faces, dtype=np.int32), -half, -half, cell_mm,
                                         n, n, bed_z))
    depth = np.asarray(_core.fill_depressions(H)) - H
    wet = depth > min_depth_mm
    lab, k = nd_label(wet, structure=np.ones((3, 3)))
    vols = np.bincount(lab.ravel(), weights=depth.ravel() * cell_mm ** 2, minlength=k + 1)[1:]
    return {"count": int(k), "max_depth_mm": float(depth.max()) if depth.size else 0.0,
            "volumes_mm3": sorted((float(v) for v in vols), reverse=True), "cell_mm": float(cell_mm),
            "time_s": time.perf_counter() - t0}
