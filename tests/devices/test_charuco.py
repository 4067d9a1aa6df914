"""Pose from synthetic camera images of ChArUco boards (OpenCV)."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fabsim.devices.calibration import CalibrationError, apply, rigid, rotation_angle_deg
from fabsim.devices.charuco import BoardSpec, board_pose, object_pose_in_film, render_board

K = np.array([[1100.0, 0, 640], [0, 1100.0, 480], [0, 0, 1]])


def test_board_pose_from_image():
    spec = BoardSpec()
    T = rigid(Rotation.from_euler("xyz", [-20, 12, 8], degrees=True).as_matrix(), [-90.0, -60.0, 700.0])
    img = render_board(spec, T, K)
    img = np.clip(img + np.random.default_rng(0).normal(0, 2, img.shape), 0, 255).astype(np.uint8)
    p = board_pose(img, K, None, spec)
    assert p.corners >= 20 and p.rms_px < 0.5
    c = np.array([[105.0, 75.0, 0.0]])          # board centre
    assert np.linalg.norm(apply(p.T_board_to_camera, c) - apply(T, c)) < 1.5
    assert rotation_angle_deg(p.T_board_to_camera[:3, :3] @ T[:3, :3].T) < 1.0
    assert p.translation_std_mm < 1.5 and p.rotation_std_deg < 1.0


def test_object_pose_from_two_boards():
    film_spec = BoardSpec()
    obj_spec = BoardSpec(squares=(5, 4), square_mm=15.0, marker_mm=11.0, dictionary="DICT_4X4_50")
    T_fb_cam = rigid(Rotation.from_euler("xyz", [-30, 5, 0], degrees=True).as_matrix(), [-180.0, -40.0, 650.0])
    T_ob_cam = rigid(Rotation.from_euler("xyz", [-10, -20, 30], degrees=True).as_matrix(), [40.0, -80.0, 560.0])
    img = render_board(film_spec, T_fb_cam, K)
    img = render_board(obj_spec, T_ob_cam, K, base=img)
    T_fb_film = rigid(np.eye(3), [-105.0, 160.0, 10.0])       # where the board is taped on the frame
    T_model_ob = rigid(Rotation.from_euler("x", 90, degrees=True).as_matrix(), [30.0, 0.0, -20.0])
    truth = T_fb_film @ np.linalg.inv(T_fb_cam) @ T_ob_cam @ T_model_ob
    fb = board_pose(img, K, None, film_spec)
    ob = board_pose(img, K, None, obj_spec)
    est = object_pose_in_film(fb, T_fb_film, ob, T_model_ob)
    c = np.zeros((1, 3))
    assert np.linalg.norm(apply(est, c) - apply(truth, c)) < 1.5
    assert rotation_angle_deg(est[:3, :3] @ truth[:3, :3].T) < 1.0


def test_no_board_in_image():
    with pytest.raises(CalibrationError, match="not in the image: 0 corners found"):
        board_pose(np.full((480, 640), 128, np.uint8), K, None, BoardSpec())
