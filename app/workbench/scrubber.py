"""The GUI's own files beside a thermoforming run's outputs, and the step
scrubber's model (no Qt).

`write_run_extras(result, folder)` writes, next to what write_thermoform_outputs
wrote (atomically each: temp file, then rename):

    air_pockets_faces.npz   pocket (m,) int32, trapped (m,) int32: per sheet
                            triangle, the air-pocket forest node of the first
                            vacuum pass (-1: none) and the pocket still holding
                            air over it at the end (-1: none); from
                            ThermoformResult.air_face_labels (all -1 when
                            pocket tracking was left out)
    step_positions.npz      positions (k, n, 3) float32 mm, the sheet after each
                            of report['steps']; rest_xy (n, 2) the flat sheet;
                            faces (m, 3); only when the run kept them
                            (thermoform(..., keep_step_positions=True))
    web_faces.npz           height (m,) float64 mm: per sheet triangle in a
                            web (ThermoformResult.web) its height above the
                            bed, NaN elsewhere

`face_fields(folder)` gives the per-triangle colour-map fields, `StepScrubber`
the sheet at any step with its own area stretch.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from fabsim.sim.files import atomic_output_file

AIR_FILE = "air_pockets_faces.npz"
STEPS_FILE = "step_positions.npz"
WEB_FILE = "web_faces.npz"


def _save_npz(path: Path, **arrays) -> None:
    with atomic_output_file(path, "run file") as tmp, open(tmp, "wb") as fh:
        np.savez(fh, **arrays)


def write_run_extras(result, folder) -> list[str]:
    """The air-pocket labels, the web heights and (when kept) the per-step positions; returns the file names written."""
    folder = Path(folder)
    m = len(result.sheet.faces)
    labels = result.air_face_labels or {}
    none = np.full(m, -1, np.int32)
    _save_npz(folder / AIR_FILE, pocket=np.asarray(labels.get("pocket", none), np.int32),
              trapped=np.asarray(labels.get("trapped", none), np.int32))
    written = [AIR_FILE]
    if result.web is not None:
        _save_npz(folder / WEB_FILE, height=np.where(result.web.face_web, result.web.face_height, np.nan))
        written.append(WEB_FILE)
    if result.step_positions is not None:
        _save_npz(folder / STEPS_FILE, positions=np.asarray(result.step_positions, np.float32),
                  rest_xy=np.asarray(result.sheet.rest_xy, np.float64),
                  faces=np.asarray(result.sheet.faces, np.int32))
        written.append(STEPS_FILE)
    return written


def face_fields(folder) -> dict:
    """Per-triangle colour-map fields of a run folder: 'air_pocket' (0 none, else
    1 + node id mod 9: neighbouring pockets in different colours),
    'trapped_air' (1 where air is still trapped at the end) and 'web' (the web's
    height above the bed in mm, NaN off the webs); each only with its file."""
    fields = {}
    f = Path(folder) / AIR_FILE
    if f.is_file():
        with np.load(f) as z:
            pocket, trapped = z["pocket"], z["trapped"]
        fields.update({"air_pocket": np.where(pocket >= 0, 1.0 + pocket % 9, 0.0),
                       "trapped_air": (trapped >= 0).astype(float)})
    w = Path(folder) / WEB_FILE
    if w.is_file():
        with np.load(w) as z:
            fields["web"] = np.asarray(z["height"], float)
    return fields


def _areas(x: np.ndarray, faces: np.ndarray) -> np.ndarray:
    e1, e2 = x[faces[:, 1]] - x[faces[:, 0]], x[faces[:, 2]] - x[faces[:, 0]]
    return 0.5 * np.linalg.norm(np.cross(e1, e2), axis=1)


class StepScrubber:
    """The sheet at step i of a run: positions (n,3) and its area stretch A/A0
    per triangle against the flat sheet."""

    def __init__(self, folder):
        z = np.load(Path(folder) / STEPS_FILE)
        self.positions = z["positions"]
        self.faces = z["faces"].astype(np.int64)
        rest = np.c_[z["rest_xy"], np.zeros(len(z["rest_xy"]))]
        self.area0 = np.maximum(_areas(rest, self.faces), 1e-12)

    @classmethod
    def open(cls, folder, n_steps: int | None = None):
        """A scrubber for the folder, or None when it holds no step positions
        (or they do not match the report's n_steps)."""
        if folder is None or not (Path(folder) / STEPS_FILE).is_file():
            return None
        s = cls(folder)
        if n_steps is not None and len(s.positions) != n_steps:
            return None
        return s

    def __len__(self) -> int:
        return len(self.positions)

    def frame(self, i: int) -> tuple[np.ndarray, np.ndarray, dict]:
        x = np.asarray(self.positions[int(i)], np.float64)
        return x, self.faces, {"area_stretch": _areas(x, self.faces) / self.area0}
