"""Synthetic calibration scenes shared by the tests (and the numbers in the report)."""
import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

from fabsim.devices import calibration as C
from fabsim.devices.scan_synth import synthesize_scan
from fabsim.resources import model_path

TWO_VIEWS = [(60.0, -420.0, 260.0), (-350.0, -200.0, 220.0)]   # a fused scan from one side (KinectFusion)
ONE_VIEW = [(60.0, -420.0, 160.0)]


def box_file(tmp_path):
    p = tmp_path / "box.stl"
    trimesh.creation.box(extents=(50.0, 35.0, 20.0)).export(p)
    return p


def model_for(name, tmp_path):
    if name == "dome":
        return C.load_model(model_path("earth", "earth_north_dome.obj"), scale=30.0), str(
            model_path("earth", "earth_north_dome.obj")), 30.0
    if name == "spot":
        return C.load_model(model_path("spot", "spot_triangulated.obj"), scale=60.0), str(
            model_path("spot", "spot_triangulated.obj")), 60.0
    p = box_file(tmp_path)
    return C.load_model(p), str(p), 1.0


def true_pose(mesh, euler_deg, xy=(10.0, -15.0), gap=8.0):
    R = Rotation.from_euler("xyz", euler_deg, degrees=True).as_matrix()
    T = C.rigid(R, np.zeros(3))
    z = C.apply(T, mesh.vertices)[:, 2].min()
    T[:3, 3] = [xy[0], xy[1], gap - z]
    return T


def scene(name, tmp_path, euler=(170.0, 8.0, 25.0), eyes=ONE_VIEW, seed=1, crop=None, include_object=True):
    model, path, scale = model_for(name, tmp_path)
    T = true_pose(model.mesh, euler)
    pts, _ = synthesize_scan(model.mesh, T, eyes=eyes, noise_mm=0.5, outlier_fraction=0.05, seed=seed, crop=crop,
                             include_object=include_object)
    return model, path, scale, T, pts


def errors(model, T_true, T_est, symmetries=(np.eye(3),)):
    """(centre error mm, rotation error deg) minimised over the shape's symmetries
    (rotations S of the model frame with S·shape = shape)."""
    c = 0.5 * (model.mesh.bounds[0] + model.mesh.bounds[1])
    best = (np.inf, np.inf)
    for S in symmetries:
        Ts = T_true.copy()
        Ts[:3, :3] = T_true[:3, :3] @ S
        Ts[:3, 3] = T_true[:3, 3] + T_true[:3, :3] @ c - Ts[:3, :3] @ c
        e_t = float(np.linalg.norm(C.apply(T_est, c[None]) - C.apply(Ts, c[None])))
        e_r = C.rotation_angle_deg(T_est[:3, :3] @ Ts[:3, :3].T)
        if e_r < best[1]:
            best = (e_t, e_r)
    return best


BOX_SYMMETRIES = [np.eye(3), np.diag([1.0, -1, -1]), np.diag([-1.0, 1, -1]), np.diag([-1.0, -1, 1])]


def axis_tilt_deg(T_true, T_est, axis=(0.0, 0.0, 1.0)):
    a, b = T_true[:3, :3] @ axis, T_est[:3, :3] @ axis
    return float(np.degrees(np.arccos(np.clip(a @ b, -1, 1))))
