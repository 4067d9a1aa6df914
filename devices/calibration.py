"""Pose of the mounted object in the film frame from a depth scan (thesis §3.4.2:
a KinectFusion scan of the object and of the four pyramid markers on the film's
fixing bars, aligned by ICP; error ≤ 1.5 mm).

    scan (PLY / PCD ASCII / XYZ, any frame, mm)
      -> voxel filter, statistical outlier removal, dominant plane (water) removed
      -> clusters (radius graph, connected components)
      -> markers: cluster centroids matched to the pyramid layout (Kabsch over
         assignments), then robust point-to-plane ICP of the four pyramids
         -> T_film<-scan
      -> object: per candidate cluster, a global search over rotations (PCA
         frames + a uniform rotation set, each a short robust ICP on a subsample),
         then full robust ICP on the best -> T_scan<-model
      -> T_film<-model = T_film<-scan · T_scan<-model, residuals, uncertainty
         (Gauss-Newton covariance σ²H⁻¹ of both fits, propagated by sampling),
         unobservable rotation axes (symmetric shapes) named.

ICP: scan points are moved into the model's frame and matched to their nearest
model surface sample (scipy cKDTree); residual r = n·(p - q); Tukey biweight
(c = 4.685 σ̂, σ̂ = 1.4826 MAD) or Huber weights; the 6x6 normal equations are
built with vectorised numpy (no per-point Python loop).

Output (`write_calibration`): the JSON `fabsim hydrograph --pose-file` reads:
{"matrix": 4x4 model->film (mm; film frame: origin at the film centre, x along
its width, y along its height, z up, water plane z = 0), ...diagnostics}.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from fabsim.sim.base_cut import BASE_CUT_AUTO
from fabsim.sim.errors import InputError
from fabsim.sim.files import check_input_file, read_input_bytes, read_input_text, SCAN_FILE_LIMIT
from fabsim.sim.model_io import load_mold, read_mesh_file
from fabsim.sim.outputs import atomic_output_dir

UNIT_SCALE_MM = {"mm": 1.0, "cm": 10.0, "m": 1000.0, "in": 25.4}


class CalibrationError(InputError):
    """The scan does not allow a pose (no object, no markers, poor fit)."""


# ----------------------------------------------------------------------------- I/O
def load_scan(path: str | Path, units: str = "mm") -> np.ndarray:
    """Point cloud -> (N, 3) float64 in mm. PLY (ASCII or binary), PCD (ASCII),
    XYZ (x y z [more columns] per line, '#' comments). NaN points (no depth) dropped."""
    p = check_input_file(path, "scan file", SCAN_FILE_LIMIT)
    ext = p.suffix.lower()
    try:
        if ext == ".ply":
            import trimesh

            obj = trimesh.load(str(p), process=False)
            pts = np.asarray(obj.vertices, dtype=np.float64)
        elif ext == ".pcd":
            pts = _read_pcd(p)
        elif ext in (".xyz", ".txt", ".pts", ".asc"):
            pts = _read_xyz(p)
        else:
            raise InputError(p, f"unknown scan format '{ext}' (PLY, PCD or XYZ)")
    except InputError:
        raise
    except Exception as exc:
        raise InputError(p, f"not a readable point cloud ({' '.join(str(exc).split())[:200]})") from None
    if pts.ndim != 2 or pts.shape[1] < 3:
        raise InputError(p, "not a point cloud with x y z")
    pts = pts[:, :3]
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) < 200:
        raise InputError(p, f"only {len(pts)} finite points: too few for a calibration (need >= 200)")
    return pts * UNIT_SCALE_MM[units]


def _read_xyz(p: Path) -> np.ndarray:
    rows = []
    for i, line in enumerate(read_input_text(p, "scan file", SCAN_FILE_LIMIT).splitlines(), 1):
        s = line.split("#", 1)[0].replace(",", " ").split()
        if not s:
            continue
        try:
            rows.append([float(v) for v in s[:3]])
        except ValueError:
            raise InputError(p, f"line {i}: expected numbers x y z, got '{line.strip()[:60]}'") from None
        if len(s) < 3:
            raise InputError(p, f"line {i}: expected x y z, got {len(s)} values")
    return np.asarray(rows, dtype=np.float64).reshape(-1, 3)


def _read_pcd(p: Path) -> np.ndarray:
    raw = read_input_bytes(p, "scan file", SCAN_FILE_LIMIT)
    header, fields, data_at = {}, None, None
    pos = 0
    while pos < len(raw):
        end = raw.find(b"\n", pos)
        end = len(raw) if end < 0 else end
        line = raw[pos:end].decode("ascii", "replace").strip()
        pos = end + 1
        if not line or line.startswith("#"):
            continue
        key, _, val = line.partition(" ")
        header[key.upper()] = val.strip()
        if key.upper() == "DATA":
            data_at = pos
            break
    if data_at is None:
        raise InputError(p, "PCD without a DATA line")
    if header["DATA"].lower() != "ascii":
        raise InputError(p, f"PCD DATA {header['DATA']} is not supported: save the cloud as ASCII PCD, PLY or XYZ")
    fields = header.get("FIELDS", "").split()
    if not all(f in fields for f in ("x", "y", "z")):
        raise InputError(p, f"PCD FIELDS '{header.get('FIELDS')}' lack x y z")
    counts = [int(c) for c in header.get("COUNT", " ".join("1" * len(fields))).split()]
    cols, k = {}, 0
    for f, c in zip(fields, counts):
        cols[f] = k
        k += c
    text = raw[data_at:].decode("ascii", "replace").split()
    vals = np.array([float(v) if v.lower() != "nan" else np.nan for v in text], dtype=np.float64)
    if vals.size % k:
        raise InputError(p, f"PCD data has {vals.size} numbers, not a multiple of {k} per point")
    vals = vals.reshape(-1, k)
    return vals[:, [cols["x"], cols["y"], cols["z"]]]


def save_xyz(path, pts: np.ndarray) -> None:
    np.savetxt(path, pts, fmt="%.4f")


def save_pcd(path, pts: np.ndarray) -> None:
    hdr = ("# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\n"
           f"COUNT 1 1 1\nWIDTH {len(pts)}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {len(pts)}\nDATA ascii\n")
    with open(path, "w") as f:
        f.write(hdr)
        np.savetxt(f, pts, fmt="%.4f")


def save_ply(path, pts: np.ndarray) -> None:
    import trimesh

    trimesh.PointCloud(pts).export(str(path))


# -------------------------------------------------------------------------- models
@dataclass
class SurfaceModel:
    """A rigid shape as dense surface samples with normals, in its own frame (mm)."""
    name: str
    points: np.ndarray
    normals: np.ndarray
    mesh: object = None
    capped_loops: int = 0
    tree: cKDTree = field(init=False, repr=False)

    def __post_init__(self):
        self.tree = cKDTree(self.points)

    @property
    def diameter(self) -> float:
        return extent(self.points)


def extent(p: np.ndarray) -> float:
    """Diagonal of the box along the principal axes (independent of the frame)."""
    c = p - p.mean(0)
    _, _, Vt = np.linalg.svd(c[:: max(1, len(c) // 5000)], full_matrices=False)
    return float(np.linalg.norm(np.ptp(c @ Vt.T, axis=0)))


def sample_mesh(mesh, n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    pts, fi = trimesh.sample.sample_surface(mesh, n, seed=seed)
    return np.asarray(pts, dtype=np.float64), np.asarray(mesh.face_normals[fi], dtype=np.float64)


def load_model(path: str | Path, units: str = "mm", scale: float = 1.0, n: int = 10000,
               cap_holes: bool = True, up: str | None = None, base_cut: str = BASE_CUT_AUTO) -> SurfaceModel:
    """The object's model in the model file's frame (mm after units/scale, as
    `fabsim hydrograph` reads the pose matrix). up: the axis the check below stands
    the model on, as --up of `fabsim hydrograph` (an open base caps on the bed only);
    base_cut: its --base-cut (sim/base_cut.py)."""
    import trimesh

    p = Path(path)
    # the check `fabsim hydrograph` makes of the same model (closed but for an open
    # base on the bed, manifold, finite, not degenerate, a plausible size in these
    # units): a model it refuses has no pose worth calibrating, and the surface
    # sampled below must be a real one. (Its placement is not used: the pose is
    # in the model file's own frame.)
    load_mold(p, units=units, scale=scale, work_area_mm=1e9, up=up, base_cut_setting=base_cut)
    if not p.is_file():
        raise InputError(p, "model file not found")
    try:
        mesh = read_mesh_file(p)  # (also text meshes that are not UTF-8)
    except Exception as exc:
        raise InputError(p, f"not a readable mesh ({' '.join(str(exc).split())[:200]})") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise InputError(p, "no triangles in the model")
    mesh = trimesh.Trimesh(np.asarray(mesh.vertices, dtype=np.float64) * UNIT_SCALE_MM[units] * float(scale),
                           np.asarray(mesh.faces), process=False)
    if not np.all(np.isfinite(mesh.vertices)):
        raise InputError(p, "non-finite vertex coordinates")
    # The reader keeps a vertex per UV seam side (OBJ) or per face corner (STL); the shape's
    # own boundary is only where the surface is open, so coincident corners are one vertex
    # here — else every seam is a "hole" that cap_boundaries fans over (spot: 15 of them).
    mesh.merge_vertices(merge_tex=True, merge_norm=True)
    mesh.remove_unreferenced_vertices()
    capped = 0
    if cap_holes:
        mesh, capped = cap_boundaries(mesh)
    pts, nrm = sample_mesh(mesh, n)
    model = SurfaceModel(p.stem, pts, nrm, mesh)
    model.capped_loops = capped
    return model


def cap_boundaries(mesh):
    """Close each open boundary loop with a fan around its centroid (a printed
    object is solid: an open shell such as the earth dome has a flat base)."""
    import trimesh

    e = np.sort(mesh.edges, axis=1)
    uniq, cnt = np.unique(e, axis=0, return_counts=True)
    bnd = set(map(tuple, uniq[cnt == 1]))
    if not bnd:
        return mesh, 0
    # directed boundary edges as they appear in faces (for the orientation)
    directed = {}
    for a, b in mesh.edges:
        if (min(a, b), max(a, b)) in bnd:
            directed[b] = a          # reversed: the cap runs the other way
    V = [np.asarray(mesh.vertices)]
    F = [np.asarray(mesh.faces)]
    nv = len(mesh.vertices)
    seen, loops = set(), 0
    for start in list(directed):
        if start in seen:
            continue
        loop, v = [], start
        while v not in seen and v in directed:
            seen.add(v)
            loop.append(v)
            v = directed[v]
        if len(loop) < 3:
            continue
        c = mesh.vertices[loop].mean(0)
        V.append(c[None])
        F.append(np.array([[loop[i], loop[(i + 1) % len(loop)], nv] for i in range(len(loop))]))
        nv += 1
        loops += 1
    out = trimesh.Trimesh(np.vstack(V), np.vstack(F), process=False)
    return out, loops


@dataclass
class Pyramid:
    base_centre_mm: tuple    # film frame
    base_mm: float = 30.0
    height_mm: float = 20.0
    yaw_deg: float = 0.0

    def mesh(self):
        import trimesh

        h, b = self.height_mm, self.base_mm / 2
        c, s = math.cos(math.radians(self.yaw_deg)), math.sin(math.radians(self.yaw_deg))
        base = np.array([[-b, -b], [b, -b], [b, b], [-b, b]]) @ np.array([[c, s], [-s, c]])
        v = np.vstack([np.c_[base, np.zeros(4)], [[0, 0, h]]]) + np.asarray(self.base_centre_mm, dtype=float)
        f = np.array([[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4], [0, 2, 1], [0, 3, 2]])
        return trimesh.Trimesh(v, f, process=False)


# the frame's four pyramids (film frame, mm): on the A4 film's fixing bars, the
# layout is irregular on purpose so that its pose is unique
DEFAULT_MARKERS = [Pyramid((-135.0, -120.0, 10.0)), Pyramid((135.0, -120.0, 10.0)),
                   Pyramid((135.0, 150.0, 10.0)), Pyramid((-135.0, 80.0, 10.0))]


def load_markers(path: str | Path | None) -> list[Pyramid]:
    """{"units": "mm", "pyramids": [{"base_centre_mm": [x,y,z], "base_mm": 30, "height_mm": 20, "yaw_deg": 0}, ...]}"""
    if path is None:
        return list(DEFAULT_MARKERS)
    p = Path(path)
    text = read_input_text(p, "markers file")
    try:
        data = json.loads(text)
        out = [Pyramid(tuple(float(v) for v in d["base_centre_mm"]), float(d.get("base_mm", 30.0)),
                       float(d.get("height_mm", 20.0)), float(d.get("yaw_deg", 0.0))) for d in data["pyramids"]]
    except (ValueError, KeyError, TypeError, RecursionError) as exc:
        raise InputError(p, f"not a markers file ({' '.join(str(exc).split())[:120]}): expected "
                         '{"pyramids": [{"base_centre_mm": [x,y,z], ...}]}') from None
    if len(out) < 3 or any(len(m.base_centre_mm) != 3 for m in out):
        raise InputError(p, "need at least 3 pyramids, each with base_centre_mm [x, y, z]")
    return out


def markers_model(pyramids: list[Pyramid], n_each: int = 3000) -> SurfaceModel:
    import trimesh

    meshes = [m.mesh() for m in pyramids]
    pts, nrm = [], []
    for i, m in enumerate(meshes):
        a, b = sample_mesh(m, n_each, seed=i)
        pts.append(a)
        nrm.append(b)
    return SurfaceModel("markers", np.vstack(pts), np.vstack(nrm), trimesh.util.concatenate(meshes))


# ---------------------------------------------------------------------------- math
def rigid(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def apply(T: np.ndarray, p: np.ndarray) -> np.ndarray:
    return p @ T[:3, :3].T + T[:3, 3]


def inv(T: np.ndarray) -> np.ndarray:
    R, t = T[:3, :3], T[:3, 3]
    return rigid(R.T, -R.T @ t)


def kabsch(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """T minimising |T a - b| (rows are points)."""
    ca, cb = a.mean(0), b.mean(0)
    U, _, Vt = np.linalg.svd((a - ca).T @ (b - cb))
    d = np.sign(np.linalg.det(Vt.T @ U.T))
    R = Vt.T @ np.diag([1, 1, d]) @ U.T
    return rigid(R, cb - R @ ca)


def rotation_angle_deg(R: np.ndarray) -> float:
    return math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(R) - 1) / 2))))


def voxel_down(p: np.ndarray, voxel: float) -> np.ndarray:
    key = np.floor(p / voxel).astype(np.int64)
    _, inv_idx, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    inv_idx = inv_idx.reshape(-1)
    out = np.zeros((len(counts), 3))
    np.add.at(out, inv_idx, p)
    return out / counts[:, None]


@dataclass
class IcpResult:
    T: np.ndarray             # scan -> model frame
    rms_mm: float             # weighted RMS of point-to-plane residuals of the inliers
    inlier_fraction: float    # share of the scan points within the inlier distance
    sigma_mm: float
    H: np.ndarray             # 6x6 Gauss-Newton matrix (rotation about `centre`, translation)
    centre: np.ndarray        # in the model frame
    iterations: int
    n: int
    coverage: float | None = None   # share of the camera-facing model samples seen in the scan

    @property
    def score(self) -> float:
        # the scan must lie on the model (inliers); how much of the model's
        # camera-facing side it shows only breaks ties (occlusion, crops)
        return self.inlier_fraction + 0.3 * (self.coverage or 0.0) - 0.03 * self.rms_mm


def robust_icp(scan: np.ndarray, model: SurfaceModel, T0: np.ndarray, iters: int = 40, max_dist: float = 10.0,
               inlier_mm: float = 2.0, loss: str = "tukey", sigma_floor: float = 0.25, tol: float = 1e-5,
               shrink: bool = True, eye: np.ndarray | None = None, scan_tree: cKDTree | None = None,
               model_step: int = 1) -> IcpResult:
    """Robust point-to-plane ICP, scan points into the model's frame (T0: initial scan -> model).

    With `eye` (the camera position in the scan's frame) and `scan_tree` (a tree
    of the scan cluster, scan frame) a second, point-to-point term pulls every
    model sample the camera faces (n·(eye - q) > 0) to its nearest scan point:
    a partial view otherwise fits anywhere inside a larger model (a patch of a
    dome slides over the sphere), the visible rim pins it. `coverage` is then the
    share of those model samples with a scan point within inlier_mm."""
    T = T0.copy()
    md = max_dist
    mpts, mnrm = model.points[::model_step], model.normals[::model_step]
    eye = None if eye is None or scan_tree is None else np.asarray(eye, dtype=float)
    it = 0

    def pairs(T, md):
        p = apply(T, scan)
        d, j = model.tree.query(p, distance_upper_bound=md)
        ok = np.isfinite(d)
        P, Q, N = p[ok], model.points[j[ok]], model.normals[j[ok]]
        if eye is None:
            return P, Q, N, None
        e = apply(T, eye[None])[0]
        front = np.einsum("ij,ij->i", e - mpts, mnrm) > 0
        mf = mpts[front]
        Ti = inv(T)
        d2, j2 = scan_tree.query(apply(Ti, mf), distance_upper_bound=md)
        ok2 = np.isfinite(d2)
        P2 = apply(T, scan_tree.data[j2[ok2]])
        return P, Q, N, (P2, mf[ok2], front.sum(), d2)

    for it in range(1, iters + 1):
        P, Q, N, two = pairs(T, md)
        if len(P) < 12:
            break
        r = np.einsum("ij,ij->i", P - Q, N)
        sigma = max(1.4826 * np.median(np.abs(r - np.median(r))), sigma_floor)

        def weights(r):
            if loss == "tukey":
                u = r / (4.685 * sigma)
                return np.where(np.abs(u) < 1, (1 - u * u) ** 2, 0.0)
            c = 1.345 * sigma
            a = np.abs(r)
            return np.where(a <= c, 1.0, c / np.maximum(a, 1e-12))

        w = weights(r)
        c0 = P.mean(0)
        J = np.hstack([np.cross(P - c0, N), N])
        H = (J * w[:, None]).T @ J
        g = (J * w[:, None]).T @ r
        if two is not None and len(two[0]) >= 6:
            P2, Q2, _, _ = two
            r2 = P2 - Q2                                   # point-to-point, 3 rows per pair
            w2 = weights(np.linalg.norm(r2, axis=1) / 1.5)
            X = P2 - c0
            for k in range(3):
                e = np.zeros(3)
                e[k] = 1.0
                Jk = np.hstack([np.cross(X, e), np.broadcast_to(e, X.shape)])
                H += (Jk * w2[:, None]).T @ Jk
                g += (Jk * w2[:, None]).T @ r2[:, k]
        try:
            delta = -np.linalg.solve(H + 1e-9 * np.trace(H) * np.eye(6), g)
        except np.linalg.LinAlgError:
            break
        Rd = Rotation.from_rotvec(delta[:3]).as_matrix()
        T = rigid(Rd, c0 - Rd @ c0 + delta[3:]) @ T
        if shrink:
            md = max(3.0 * inlier_mm, min(md, 6.0 * sigma + 2.0 * inlier_mm))
        if np.linalg.norm(delta[:3]) < tol and np.linalg.norm(delta[3:]) < tol * 100:
            break
    p = apply(T, scan)
    d, j = model.tree.query(p, distance_upper_bound=max(md, 3 * inlier_mm))
    inl = np.isfinite(d) & (d < inlier_mm)
    rin = np.einsum("ij,ij->i", p[inl] - model.points[j[inl]], model.normals[j[inl]]) if inl.any() else np.zeros(1)
    c0 = p[inl].mean(0) if inl.any() else p.mean(0)
    if inl.sum() >= 6:
        Ji = np.hstack([np.cross(p[inl] - c0, model.normals[j[inl]]), model.normals[j[inl]]])
        Hf = Ji.T @ Ji
    else:
        Hf = np.zeros((6, 6))
    coverage = None
    if eye is not None:
        _, _, _, two = pairs(T, 3 * inlier_mm)
        coverage = float(np.mean(two[3] < inlier_mm)) if two[2] else 0.0
    return IcpResult(T, float(np.sqrt(np.mean(rin ** 2))), float(inl.mean()), float(np.std(rin)), Hf, c0, it,
                     len(scan), coverage)


def rotation_candidates(n_random: int = 48, seed: int = 7) -> np.ndarray:
    """The 24 rotations of the cube group plus a fixed uniform random set."""
    cube = Rotation.create_group("O").as_matrix()
    rnd = Rotation.random(n_random, random_state=seed).as_matrix()
    return np.concatenate([cube, rnd])


def pca_frame(p: np.ndarray) -> np.ndarray:
    c = p - p.mean(0)
    w, V = np.linalg.eigh(c.T @ c)
    V = V[:, ::-1]
    if np.linalg.det(V) < 0:
        V[:, 2] *= -1
    return V


# ---------------------------------------------------------------------- pipeline
@dataclass
class Fit:
    T_model_to_scan: np.ndarray
    icp: IcpResult
    cluster: int
    n_points: int


def _clusters(p: np.ndarray, radius: float) -> np.ndarray:
    tree = cKDTree(p)
    pairs = tree.query_pairs(radius, output_type="ndarray")
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(p), len(p)))
    _, labels = connected_components(g, directed=False)
    return labels


def _remove_outliers(p: np.ndarray, k: int = 8) -> np.ndarray:
    d, _ = cKDTree(p).query(p, k=k + 1)
    m = d[:, 1:].mean(1)
    med = np.median(m)
    mad = 1.4826 * np.median(np.abs(m - med))
    return p[m <= med + 3.0 * max(mad, 0.1 * med)]


def _remove_plane(p: np.ndarray, tol: float, min_share: float = 0.15, trials: int = 300, seed: int = 3):
    """Dominant plane (the water / the bed) by RANSAC, vectorised over trials in batches."""
    rng = np.random.default_rng(seed)
    best, best_n = None, 0
    sub = p[rng.choice(len(p), min(len(p), 4000), replace=False)]
    for _ in range(trials // 50):
        idx = rng.integers(0, len(p), size=(50, 3))
        a, b, c = p[idx[:, 0]], p[idx[:, 1]], p[idx[:, 2]]
        nrm = np.cross(b - a, c - a)
        ln = np.linalg.norm(nrm, axis=1)
        good = ln > 1e-9
        nrm = nrm[good] / ln[good, None]
        dd = np.abs(np.einsum("tij,tj->ti", sub[None, :, :] - a[good][:, None, :], nrm))
        cnt = (dd < tol).sum(1)
        if cnt.size and cnt.max() > best_n:
            best_n = int(cnt.max())
            k = int(cnt.argmax())
            best = (a[good][k], nrm[k])
    if best is None or best_n < min_share * len(sub):
        return p, None
    a, nrm = best
    # refine by least squares on the inliers
    d = np.abs((p - a) @ nrm)
    inl = p[d < tol]
    c = inl.mean(0)
    nrm = np.linalg.svd(inl - c, full_matrices=False)[2][-1]
    d = np.abs((p - c) @ nrm)
    return p[d >= 2.5 * tol], (c, nrm, int((d < 2.5 * tol).sum()))


def register_object(points: np.ndarray, model: SurfaceModel, labels: np.ndarray, candidates: list[int],
                    inlier_mm: float, eye: np.ndarray | None = None, n_coarse: int = 300,
                    good_inliers: float = 0.9, partial_inliers: float = 0.45) -> list[Fit]:
    """Global search then fine ICP per candidate cluster. Round 1 starts each
    rotation with the cluster's centroid on the model's (camera-facing)
    centroid; when the best fit explains between `partial_inliers` and
    `good_inliers` of the cluster (a part matches: a cropped or occluded view,
    whose centroid is far from the model's; below that it is not the object,
    measured: 0.40 for a box against the dome model), round 2 retries
    every rotation from six shifted positions (on fewer points) (± a quarter of the model's size
    along its principal axes)."""
    rng = np.random.default_rng(0)
    rots = rotation_candidates()
    fits = []
    mc = model.points.mean(0)
    k = max(1, len(model.points) // 3000)
    coarse = SurfaceModel(model.name, model.points[::k], model.normals[::k])
    step_coarse = max(1, len(coarse.points) // 400)
    step_full = max(1, len(model.points) // 4000)
    Vm = pca_frame(model.points)
    shifts = [np.zeros(3)] + [sg * 0.25 * model.diameter * Vm[:, a] for a in range(3) for sg in (1, -1)]
    for lab in candidates:
        cl = points[labels == lab]
        tree = cKDTree(cl)
        sub = cl[rng.choice(len(cl), min(len(cl), n_coarse), replace=False)]
        cc = cl.mean(0)
        Vs = pca_frame(cl)
        starts = []
        for sx, sy in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
            Vs2 = Vs * np.array([sx, sy, sx * sy])
            starts.append(Vm @ Vs2.T)              # scan -> model rotation
        starts += list(rots)
        full = cl if len(cl) <= 4000 else cl[rng.choice(len(cl), 4000, replace=False)]
        for rnd, offs in enumerate((shifts[:1], shifts[1:])):
            sub_r = sub if rnd == 0 else sub[:120]     # round 2: 6x the starts, cheaper each
            scored = []
            for R in starts:
                m0 = mc
                if eye is not None:
                    # a partial view shows the side facing the camera: start with
                    # its centroid on the centroid of the model's facing side
                    dirm = R @ (eye - cc)
                    facing = coarse.normals @ dirm > 0
                    if facing.sum() > 10:
                        m0 = coarse.points[facing].mean(0)
                for off in offs:
                    T0 = rigid(R, m0 + off - R @ cc)
                    res = robust_icp(sub_r, coarse, T0, iters=10 if rnd == 0 else 6, max_dist=0.25 * model.diameter + 5,
                                     inlier_mm=2 * inlier_mm, sigma_floor=0.5, eye=eye, scan_tree=tree,
                                     model_step=step_coarse)
                    scored.append((res.score, res.T))
            scored.sort(key=lambda s: -s[0])
            for _, T in scored[:2]:
                res = robust_icp(full, model, T, iters=30, max_dist=10.0, inlier_mm=inlier_mm, eye=eye,
                                 scan_tree=tree, model_step=step_full)
                res = robust_icp(full, model, res.T, iters=20, max_dist=4 * inlier_mm, inlier_mm=inlier_mm, eye=eye,
                                 scan_tree=tree, model_step=step_full)
                fits.append(Fit(inv(res.T), res, lab, len(cl)))
            best = max(f.icp.inlier_fraction for f in fits if f.cluster == lab)
            if best >= good_inliers or best < partial_inliers:
                break
    fits.sort(key=lambda f: -f.icp.score)
    return fits


def register_markers(points: np.ndarray, labels: np.ndarray, pyramids: list[Pyramid], model: SurfaceModel,
                     inlier_mm: float) -> tuple[np.ndarray, IcpResult, list[int]]:
    """-> (T_scan_to_film, icp, cluster labels used)."""
    from itertools import combinations, permutations

    size = max(math.hypot(m.base_mm, m.base_mm) for m in pyramids) + 10
    labs, cents = [], []
    for lab in np.unique(labels):
        cl = points[labels == lab]
        if len(cl) < 15:
            continue
        if extent(cl) <= 1.5 * size:
            labs.append(lab)
            cents.append(cl.mean(0))
    # visible part of a pyramid: its sides, centroid about h/3 above the base
    mk = np.array([np.asarray(m.base_centre_mm) + [0, 0, m.height_mm / 3] for m in pyramids])
    if len(labs) < 3:
        raise CalibrationError(None, f"the scan shows {len(labs)} marker-sized clusters: need at least 3 of the "
                               f"frame's {len(pyramids)} pyramids in view")
    cents = np.array(cents)
    best = []
    nm = len(pyramids)
    for k in (min(4, nm, len(labs)), 3):
        for ci in combinations(range(len(labs)), k):
            for mi in permutations(range(nm), k):
                T = kabsch(cents[list(ci)], mk[list(mi)])
                e = np.sqrt(np.mean(np.sum((apply(T, cents[list(ci)]) - mk[list(mi)]) ** 2, 1)))
                best.append((e, -k, ci, T))
        if best and min(b[0] for b in best) < 8.0:
            break
    best.sort(key=lambda b: (b[0] + 3.0 * b[1]))
    results = []
    rng = np.random.default_rng(2)
    for e, _, ci, T in best[:3]:
        use = [labs[i] for i in ci]
        pts = points[np.isin(labels, use)]
        if len(pts) > 3000:
            pts = pts[rng.choice(len(pts), 3000, replace=False)]
        res = robust_icp(pts, model, T, iters=30, max_dist=15.0, inlier_mm=inlier_mm)
        res = robust_icp(pts, model, res.T, iters=20, max_dist=4 * inlier_mm, inlier_mm=inlier_mm)
        results.append((res.score, res, use))
    results.sort(key=lambda r: -r[0])
    _, res, use = results[0]
    if res.inlier_fraction < 0.6:
        raise CalibrationError(None, f"the frame's pyramid markers are not found in the scan: the best match has "
                               f"{100 * res.inlier_fraction:.0f} % of the scan's marker points within {inlier_mm:g} mm "
                               "of a pyramid; check that the pyramids are in view and that the markers file matches "
                               "the frame")
    return res.T, res, use


def _cov(res: IcpResult) -> np.ndarray:
    """Covariance of the 6-vector (rotation vector about res.centre, translation), model frame."""
    H = res.H
    s2 = res.rms_mm ** 2
    w, V = np.linalg.eigh(H)
    w = np.maximum(w, 1e-12 * max(w.max(), 1e-12))
    return s2 * (V / w) @ V.T


def filter_scan(scan: np.ndarray, voxel_mm: float):
    """The scan's points worth matching, clustered: voxel filter, outliers, the dominant
    plane (the water) and outliers again. Returns (p (m,3) mm, labels (m,) cluster per
    point, plane: None or _remove_plane's (point, normal, count))."""
    p = voxel_down(scan, voxel_mm)
    p = _remove_outliers(p)
    p, plane = _remove_plane(p, tol=max(1.5 * voxel_mm, 2.0))
    p = _remove_outliers(p)
    return p, _clusters(p, radius=3.0 * voxel_mm), plane


def object_candidates(p: np.ndarray, labels: np.ndarray, used, model: SurfaceModel, where) -> list:
    """The clusters that may be the object: not a marker, 50 points or more, no larger
    than the model (1.3 diameters + 5 mm); the three largest, each at least a quarter of
    the largest. CalibrationError when there is none."""
    diam = model.diameter
    cand = []
    for lab, cnt in zip(*np.unique(labels, return_counts=True)):
        if lab in used or cnt < 50:
            continue
        if extent(p[labels == lab]) <= 1.3 * diam + 5:
            cand.append((cnt, lab))
    cand = sorted(cand, reverse=True)[:3]
    cand = [lab for cnt, lab in cand if cnt >= 0.25 * cand[0][0]] if cand else []
    if not cand:
        raise CalibrationError(where, f"the scan does not contain the object '{model.name}': no cluster of points "
                               f"besides the markers fits its size ({diam:.0f} mm across)")
    return cand


def check_object_fit(f: Fit, model: SurfaceModel, where, inlier_mm: float, min_inliers: float,
                     max_rms_mm: float) -> None:
    """CalibrationError unless the object's best fit explains min_inliers of its cluster
    within inlier_mm, at RMS <= max_rms_mm, and sees 25 % of the camera-facing surface."""
    cov = f.icp.coverage
    if f.icp.inlier_fraction < min_inliers or f.icp.rms_mm > max_rms_mm or (cov is not None and cov < 0.25):
        extra = "" if cov is None else f", and {100 * cov:.0f} % of the model's camera-facing surface is in the scan"
        raise CalibrationError(where, f"the scan does not contain the object '{model.name}': the best match explains "
                               f"only {100 * f.icp.inlier_fraction:.0f} % of a {f.n_points}-point cluster within "
                               f"{inlier_mm:g} mm (RMS {f.icp.rms_mm:.2f} mm){extra}; need {100 * min_inliers:.0f} % "
                               f"and <= {max_rms_mm:g} mm" + ("" if cov is None else ", and 25 % of the surface"))


def sample_pose_spread(f: Fit, mres: IcpResult, T_s2f: np.ndarray, T: np.ndarray, centre_model: np.ndarray,
                       n_samples: int) -> tuple[np.ndarray, np.ndarray]:
    """Draws of the model -> film pose from both fits' Gauss-Newton covariances: the
    object centre's film position (n, 3) mm and the rotation away from T (n, 3) degrees
    (rotation vectors). Seeded: the same fits give the same draws."""
    rng = np.random.default_rng(1)
    Co, Cm = _cov(f.icp), _cov(mres)
    samples_t, samples_r = [], []
    for _ in range(n_samples):
        do = rng.multivariate_normal(np.zeros(6), Co)
        dm = rng.multivariate_normal(np.zeros(6), Cm)
        Po = _perturb(do, f.icp.centre)                       # acts on the model frame (scan->model)
        Pm = _perturb(dm, mres.centre)                        # acts on the film frame (scan->film)
        Ts = (Pm @ T_s2f) @ inv(Po @ f.icp.T)
        samples_t.append(apply(Ts, centre_model[None])[0])
        samples_r.append(Rotation.from_matrix(Ts[:3, :3] @ T[:3, :3].T).as_rotvec())
    return np.array(samples_t), np.degrees(np.array(samples_r))


def unobservable_axes(icp: IcpResult, model: SurfaceModel, T: np.ndarray) -> tuple[list, list, list]:
    """The rotation axes the object's shape does not determine (symmetric shapes): the
    eigen-directions of the fit's rotation block (Schur complement of the translation)
    below 3 % of a reference stiffness. Returns (axes [{'axis_film', 'relative_stiffness'}],
    warnings, the three relative stiffnesses)."""
    H = icp.H
    w, V = np.linalg.eigh(H[:3, :3] - H[:3, 3:] @ np.linalg.pinv(H[3:, 3:]) @ H[3:, :3])
    ref = np.trace(H[3:, 3:]) / 3 * (0.5 * model.diameter) ** 2
    unobs, warnings = [], []
    for k in range(3):
        if w[k] < 3e-2 * ref:
            axis_film = T[:3, :3] @ V[:, k]
            unobs.append({"axis_film": axis_film.tolist(), "relative_stiffness": float(w[k] / ref)})
            warnings.append(f"rotation about the axis {np.round(axis_film, 3).tolist()} (film frame) is not "
                            "determined by the object's shape (it is symmetric about it): the scan cannot "
                            "measure it; mark the object or use the ArUco board")
    return unobs, warnings, (w / ref).tolist()


def rotation_spread_deg(sr: np.ndarray, unobs: list) -> float:
    """Standard deviation (degrees) of the sampled rotations (n, 3) about the axes the
    shape determines: the unobservable ones are projected out."""
    Csr = np.cov(sr.T)
    if unobs:
        A = np.array([u["axis_film"] for u in unobs])
        Pp = np.eye(3) - A.T @ np.linalg.pinv(A @ A.T) @ A
        Csr = Pp @ Csr @ Pp
    return float(np.sqrt(max(np.trace(Csr), 0.0)))


def calibrate(scan: np.ndarray, model: SurfaceModel, pyramids: list[Pyramid] | None = None, voxel_mm: float = 1.5,
              inlier_mm: float = 2.0, scan_name: str | None = None, min_inliers: float = 0.7,
              max_rms_mm: float = 1.5, n_samples: int = 400, viewpoint=(0.0, 0.0, 0.0)) -> dict:
    """Scan (mm, any frame) + the object's model + the frame's pyramids -> calibration dict
    with 'matrix' (model -> film). Raises CalibrationError when the scan does not show
    the markers or the object. `viewpoint`: the camera position in the scan's frame
    (depth cameras and KinectFusion save clouds in the first camera's frame: the
    origin); None switches the visibility term off."""
    tm = {"t0": time.perf_counter()}
    pyramids = pyramids or list(DEFAULT_MARKERS)
    mkm = markers_model(pyramids)
    where = scan_name
    p, labels, plane = filter_scan(scan, voxel_mm)
    tm["filter"] = time.perf_counter()
    try:
        T_s2f, mres, used = register_markers(p, labels, pyramids, mkm, inlier_mm)
    except CalibrationError as exc:
        raise CalibrationError(where, exc.problem) from None
    tm["markers"] = time.perf_counter()
    cand = object_candidates(p, labels, used, model, where)
    fits = register_object(p, model, labels, cand, inlier_mm,
                           eye=None if viewpoint is None else np.asarray(viewpoint, dtype=float))
    f = fits[0]
    tm["object"] = time.perf_counter()
    check_object_fit(f, model, where, inlier_mm, min_inliers, max_rms_mm)
    T = T_s2f @ f.T_model_to_scan                                         # model -> film
    centre_model = 0.5 * (model.mesh.bounds[0] + model.mesh.bounds[1]) if model.mesh is not None else model.points.mean(0)
    st, sr = sample_pose_spread(f, mres, T_s2f, T, centre_model, n_samples)
    unobs, warnings, stiffness = unobservable_axes(f.icp, model, T)
    return {
        "matrix": T.tolist(),
        "units": "mm",
        "frame": "film: origin at the film centre, x along its width, y along its height, z up, water plane z = 0",
        "maps": "model file coordinates (mm after --units/--scale) -> film frame",
        "scan_to_film": T_s2f.tolist(),   # the scan's frame -> film (from the markers; the GUI's residual map)
        "model": model.name,
        "scan": str(scan_name) if scan_name else None,
        "object_centre_film_mm": apply(T, centre_model[None])[0].tolist(),
        "lowest_point_above_water_mm": float(apply(T, model.points)[:, 2].min()),
        "residual": {
            "object_rms_mm": f.icp.rms_mm, "object_inlier_fraction": f.icp.inlier_fraction,
            "object_points": f.n_points, "object_icp_iterations": f.icp.iterations,
            "object_view_coverage": f.icp.coverage,
            "markers_rms_mm": mres.rms_mm, "markers_inlier_fraction": mres.inlier_fraction,
            "markers_used": len(used),
        },
        "uncertainty": {
            "method": "Gauss-Newton covariance s²·H⁻¹ of both ICP fits, propagated by sampling "
                      f"({n_samples} draws)",
            "centre_std_mm": st.std(0).tolist(),
            "centre_std_norm_mm": float(np.sqrt(np.trace(np.cov(st.T)))),
            "rotation_std_deg": rotation_spread_deg(sr, unobs),
            "rotation_std_about": "the axes the shape determines" if unobs else "all axes",
            "unobservable_rotation_axes": unobs,
            "rotation_stiffness": stiffness,
        },
        "scan_points": {"raw": int(len(scan)), "after_filtering": int(len(p)),
                        "plane_removed": None if plane is None else {"normal": plane[1].tolist(),
                                                                      "points": plane[2]}},
        "warnings": warnings,
        "timings_s": {"filter": tm["filter"] - tm["t0"], "markers": tm["markers"] - tm["filter"],
                      "object": tm["object"] - tm["markers"], "total": time.perf_counter() - tm["t0"]},
    }


def _perturb(d: np.ndarray, c: np.ndarray) -> np.ndarray:
    R = Rotation.from_rotvec(d[:3]).as_matrix()
    return rigid(R, c - R @ c + d[3:])


def write_calibration(result: dict, out_dir: str | Path) -> Path:
    """pose.json (for --pose-file) in out_dir, atomically (sim/outputs.atomic_output_dir)."""
    out_dir = Path(out_dir)
    with atomic_output_dir(out_dir) as tmp:
        (tmp / "pose.json").write_text(json.dumps(result, indent=2))
    return out_dir / "pose.json"
