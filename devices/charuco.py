"""Pose from camera images of ChArUco boards (OpenCV), the alternative to the
depth scan (issue 8): one board taped at a known place on the film frame gives
camera -> film; a second board on the object's holder, at a known offset from
the model (the fixture's drawing), gives object -> camera; together the
object's pose in the film frame, written in the same pose.json as the scan
calibration.

`board_pose(image, K, dist, board)` detects the board (cv2.aruco.CharucoDetector),
solves the planar PnP (IPPE, then Levenberg-Marquardt), and returns the board ->
camera transform with the reprojection RMS and a covariance from the
projection Jacobian (σ² (JᵀJ)⁻¹)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


from fabsim.devices.calibration import CalibrationError, inv, rigid


@dataclass
class BoardSpec:
    squares: tuple = (7, 5)          # squares along x, y
    square_mm: float = 30.0
    marker_mm: float = 22.0
    dictionary: str = "DICT_5X5_100"

    def board(self):
        import cv2

        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard(tuple(self.squares), float(self.square_mm), float(self.marker_mm), d)

    @property
    def size_mm(self) -> tuple:
        return (self.squares[0] * self.square_mm, self.squares[1] * self.square_mm)


@dataclass
class BoardPose:
    T_board_to_camera: np.ndarray
    rms_px: float
    corners: int
    cov6: np.ndarray                 # covariance of (rvec rad, tvec mm)

    @property
    def translation_std_mm(self) -> float:
        return float(np.sqrt(np.trace(self.cov6[3:, 3:])))

    @property
    def rotation_std_deg(self) -> float:
        return float(np.degrees(np.sqrt(np.trace(self.cov6[:3, :3]))))


def board_pose(image: np.ndarray, K: np.ndarray, dist: np.ndarray | None, spec: BoardSpec,
               min_corners: int = 6) -> BoardPose:
    import cv2

    gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    board = spec.board()
    det = cv2.aruco.CharucoDetector(board)
    ch_corners, ch_ids, _, _ = det.detectBoard(gray)
    n = 0 if ch_ids is None else len(ch_ids)
    if n < min_corners:
        raise CalibrationError(None, f"the ChArUco board ({spec.squares[0]}x{spec.squares[1]}, {spec.dictionary}) is "
                               f"not in the image: {n} corners found, need {min_corners}")
    obj, img = board.matchImagePoints(ch_corners, ch_ids)
    dist = np.zeros(5) if dist is None else np.asarray(dist, dtype=np.float64)
    K = np.asarray(K, dtype=np.float64)
    ok, rvec, tvec = cv2.solvePnP(obj, img, K, dist, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        raise CalibrationError(None, "solvePnP failed on the ChArUco corners")
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, K, dist, rvec, tvec)
    proj, J = cv2.projectPoints(obj, rvec, tvec, K, dist)
    res = (proj.reshape(-1, 2) - img.reshape(-1, 2)).ravel()
    rms = float(np.sqrt(np.mean(res ** 2)))
    J6 = J[:, :6]
    dof = max(len(res) - 6, 1)
    s2 = float(res @ res) / dof
    cov = s2 * np.linalg.pinv(J6.T @ J6)
    R, _ = cv2.Rodrigues(rvec)
    return BoardPose(rigid(R, tvec.ravel()), rms, n, cov)


def object_pose_in_film(film_board: BoardPose, T_board_to_film: np.ndarray, object_board: BoardPose,
                        T_model_to_object_board: np.ndarray) -> np.ndarray:
    """model -> film = (board -> film) · (camera -> film board) · (object board -> camera) · (model -> object board)."""
    return (T_board_to_film @ inv(film_board.T_board_to_camera) @ object_board.T_board_to_camera
            @ T_model_to_object_board)


def render_board(spec: BoardSpec, T_board_to_camera: np.ndarray, K: np.ndarray, size=(1280, 960),
                 px_per_mm: float = 6.0, background: int = 128, base: np.ndarray | None = None) -> np.ndarray:
    """A synthetic camera image of the board at a pose (pinhole, no distortion), for tests."""
    import cv2

    w_mm, h_mm = spec.size_mm
    src = spec.board().generateImage((int(round(w_mm * px_per_mm)), int(round(h_mm * px_per_mm))), marginSize=0)
    # board pixel (u, v) -> board point (u/s, v/s, 0) mm -> camera image
    S = np.diag([1.0 / px_per_mm, 1.0 / px_per_mm, 1.0])
    R, t = T_board_to_camera[:3, :3], T_board_to_camera[:3, 3]
    H = np.asarray(K) @ np.c_[R[:, 0], R[:, 1], t] @ S
    out = np.full((size[1], size[0]), background, np.uint8) if base is None else base.copy()
    warped = cv2.warpPerspective(src, H, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    mask = cv2.warpPerspective(np.full_like(src, 255), H, size, flags=cv2.INTER_NEAREST, borderValue=0)
    out[mask > 0] = warped[mask > 0]
    return out
