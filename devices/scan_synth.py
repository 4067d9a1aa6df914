"""Synthetic depth scans for testing the calibration (what a depth camera over
the dipping machine would see): the object at a known pose in the film frame,
the frame's pyramid markers, the water surface, seen from one camera position
(back faces and occluded points removed with a z-buffer), in the camera's own
frame, with Gaussian noise and uniform outliers."""
from __future__ import annotations

import numpy as np

from fabsim.devices.calibration import DEFAULT_MARKERS, Pyramid, apply, inv, rigid


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Camera -> film transform; camera looks along +z, x right, y down."""
    eye, target, up = (np.asarray(v, dtype=float) for v in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return rigid(np.c_[x, y, z], eye)


def synthesize_scan(object_mesh, T_model_to_film: np.ndarray, pyramids: list[Pyramid] | None = None,
                    eyes=((60.0, -420.0, 160.0),), target=None, noise_mm: float = 0.5, outlier_fraction: float = 0.05,
                    density_per_mm2: float = 0.5, water=True, include_object=True, crop=None, seed: int = 0,
                    image=(640, 480), focal_px: float = 525.0):
    """-> (points in the first camera's frame (N,3), T_camera_to_film). Several
    `eyes` merge their views (as KinectFusion does when the camera is moved);
    `crop(points_film) -> mask` keeps only part of the view (a partial scan)."""
    import trimesh

    rng = np.random.default_rng(seed)
    pyramids = DEFAULT_MARKERS if pyramids is None else pyramids
    meshes = []
    if include_object:
        m = object_mesh.copy()
        m.apply_transform(T_model_to_film)
        meshes.append(m)
    meshes += [p.mesh() for p in pyramids]
    if water:
        w = trimesh.creation.box(extents=(260.0, 340.0, 1.0))
        w.apply_translation((0, 0, -0.5))
        meshes.append(w)
    scene = trimesh.util.concatenate(meshes)
    target = np.zeros(3) if target is None else np.asarray(target, dtype=float)
    n = int(scene.area * density_per_mm2)
    all_pts, all_nrm = trimesh.sample.sample_surface(scene, n, seed=seed)
    all_nrm = scene.face_normals[all_nrm]
    T_c2f = look_at(eyes[0], target)
    views = []
    for eye in eyes:
        views.append(_view(all_pts, all_nrm, np.asarray(eye, dtype=float), look_at(eye, target), image, focal_px))
    pts = np.unique(np.vstack(views), axis=0)
    if crop is not None:
        pts = pts[crop(pts)]
    pc = apply(inv(T_c2f), pts)
    # noise along the viewing ray (depth noise) plus a little lateral
    ray = pc / np.linalg.norm(pc, axis=1, keepdims=True)
    pc = pc + ray * rng.normal(0, noise_mm, (len(pc), 1)) + rng.normal(0, 0.3 * noise_mm, pc.shape)
    n_out = int(round(outlier_fraction * len(pc) / max(1e-9, 1 - outlier_fraction)))
    lo, hi = pc.min(0), pc.max(0)
    out = rng.uniform(lo, hi, (n_out, 3))
    allp = np.vstack([pc, out])
    rng.shuffle(allp)
    return allp, T_c2f


def _view(pts, nrm, eye, T_c2f, image, focal_px):
    front = np.einsum("ij,ij->i", eye - pts, nrm) > 0
    pts = pts[front]
    # z-buffer over the triangles' samples: a dense set decides visibility
    pc = apply(inv(T_c2f), pts)
    ok = pc[:, 2] > 1.0
    pts, pc = pts[ok], pc[ok]
    u = np.round(focal_px * pc[:, 0] / pc[:, 2] + image[0] / 2).astype(int)
    v = np.round(focal_px * pc[:, 1] / pc[:, 2] + image[1] / 2).astype(int)
    inside = (u >= 0) & (u < image[0]) & (v >= 0) & (v < image[1])
    pts, pc, u, v = pts[inside], pc[inside], u[inside], v[inside]
    zbuf = np.full(image[0] * image[1], np.inf)
    pix = v * image[0] + u
    np.minimum.at(zbuf, pix, pc[:, 2])
    vis = pc[:, 2] <= zbuf[pix] + 2.0
    pts, pc = pts[vis], pc[vis]
    return pts
