"""Calibration panel: the object's pose in the film frame from a depth scan
(devices/calibration.py via app/workbench/calibration_job.py, in the window's worker
thread). Shows the residual as a colour map on the scan in the viewport, the
pose and its uncertainty; saves the pose JSON (`--pose-file`'s form) and hands
it to the hydrographics panel as its pose."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from PySide6.QtCore import Qt
from PySide6.QtWidgets import (QComboBox, QDoubleSpinBox, QFileDialog, QFormLayout, QHBoxLayout, QLabel, QLineEdit,
                               QPushButton, QVBoxLayout, QWidget)

from fabsim.app.gui.panels import path_row
from fabsim.app.workbench.calibration_job import run_calibration, write_pose_file
from fabsim.sim.errors import InputError

SCAN_FILTER = "Point clouds (*.ply *.pcd *.xyz *.txt);;All files (*)"


def pose_text(result: dict) -> str:
    """The pose and its uncertainty as a few lines (from calibrate()'s dict)."""
    from scipy.spatial.transform import Rotation

    T = np.asarray(result["matrix"], float)
    rx, ry, rz = Rotation.from_matrix(T[:3, :3]).as_euler("xyz", degrees=True)
    r, u = result["residual"], result["uncertainty"]
    c = result["object_centre_film_mm"]
    lines = [f"rotation (xyz) {rx:.2f}°, {ry:.2f}°, {rz:.2f}°; translation {T[0, 3]:.2f}, {T[1, 3]:.2f}, "
             f"{T[2, 3]:.2f} mm",
             f"object centre {c[0]:.1f}, {c[1]:.1f}, {c[2]:.1f} mm; lowest point "
             f"{result['lowest_point_above_water_mm']:.2f} mm above the water",
             f"residual: object RMS {r['object_rms_mm']:.2f} mm ({100 * r['object_inlier_fraction']:.0f} % inliers), "
             f"markers RMS {r['markers_rms_mm']:.2f} mm ({r['markers_used']} used)",
             f"uncertainty: centre ± {u['centre_std_norm_mm']:.2f} mm, rotation ± {u['rotation_std_deg']:.2f}° "
             f"({u['rotation_std_about']})"]
    lines += [f"⚠ {w}" for w in result.get("warnings", [])]
    return "\n".join(lines)


class CalibrationPanel(QWidget):
    def __init__(self, window):
        super().__init__()
        self.w = window
        self.outcome = None
        self.pose_path: Path | None = None
        lay = QVBoxLayout(self)
        form = QFormLayout()
        self.scan_edit = QLineEdit()
        self.scan_edit.setPlaceholderText("depth scan: PLY, PCD or XYZ")
        form.addRow("Scan", path_row(self.scan_edit, self._browse_scan))
        self.scan_units = QComboBox()
        self.scan_units.addItems(["mm", "cm", "m", "in"])
        form.addRow("Scan units", self.scan_units)
        self.model_edit = QLineEdit()
        self.model_edit.setPlaceholderText("(the project's model)")
        form.addRow("Model", self.model_edit)
        self.markers_edit = QLineEdit()
        self.markers_edit.setPlaceholderText("(the built-in pyramid layout)")
        form.addRow("Markers", self.markers_edit)
        self.voxel = QDoubleSpinBox()
        self.voxel.setRange(0.1, 20.0)
        self.voxel.setValue(1.5)
        self.voxel.setSuffix(" mm")
        form.addRow("Voxel filter", self.voxel)
        self.viewpoint = QLineEdit("0,0,0")
        self.viewpoint.setToolTip("camera position in the scan's frame (depth cameras: the origin), or none")
        form.addRow("Viewpoint", self.viewpoint)
        lay.addLayout(form)
        self.run_button = QPushButton("Register the scan")
        self.run_button.clicked.connect(lambda: self.run())
        lay.addWidget(self.run_button)
        self.summary = QLabel("no calibration yet")
        self.summary.setWordWrap(True)
        self.summary.setTextInteractionFlags(Qt.TextSelectableByMouse)
        lay.addWidget(self.summary)
        row = QHBoxLayout()
        self.save_button = QPushButton("Save pose…")
        self.save_button.clicked.connect(lambda: self.save_pose())
        self.use_button = QPushButton("Use as hydrographics pose")
        self.use_button.clicked.connect(lambda: self.use_pose())
        for b in (self.save_button, self.use_button):
            b.setEnabled(False)
            row.addWidget(b)
        lay.addLayout(row)
        lay.addStretch(1)

    def _browse_scan(self):
        f, _ = QFileDialog.getOpenFileName(self, "Depth scan", "", SCAN_FILTER)
        if f:
            self.scan_edit.setText(f)

    def _model(self):
        """(path, units, scale): the field's model, else the project's with its placement's units and scale
        (the pose matrix maps the model file's coordinates after units/scale, as hydrograph reads it)."""
        p = self.w.project
        text = self.model_edit.text().strip()
        if text:
            return text, "mm", 1.0
        return p.model_path, p.placement.units, float(p.placement.scale)

    def run(self) -> bool:
        scan = self.scan_edit.text().strip()
        model, units, scale = self._model()
        if not scan:
            self.w.show_message("Calibration", "Choose a scan file (PLY, PCD or XYZ) first.")
            return False
        if not model:
            self.w.show_message("Calibration", "Load the object's model (or name it in the Model field) first.")
            return False
        vp = self.viewpoint.text().strip()
        if vp.lower() == "none":
            view = None
        else:
            try:
                view = tuple(float(v) for v in vp.split(","))
                assert len(view) == 3 and all(math.isfinite(v) for v in view)
            except (ValueError, AssertionError):
                self.w.show_message("Calibration", f"Viewpoint must be X,Y,Z (mm, scan frame) or none (got '{vp}').")
                return False
        markers = self.markers_edit.text().strip() or None
        # the project's model is checked standing as it is placed (an open base closes on the bed only)
        up = self.w.project.placement.up if model == self.w.project.model_path else None
        kw = dict(units=units, scale=scale, scan_units=self.scan_units.currentText(), markers_path=markers,
                  voxel_mm=self.voxel.value(), viewpoint=view, up=up)

        def register(_inputs, out, progress, cancel):
            oc = run_calibration(scan, model, progress=progress, cancel=cancel, **kw)
            write_pose_file(oc.result, Path(out) / "pose.json")
            return oc.result, oc

        return self.w.start_pipeline("calibration", register)

    def set_running(self, running: bool) -> None:
        """One job at a time: no registration while a job runs."""
        self.run_button.setEnabled(not running)

    def job_done(self, folder, result: dict, outcome) -> None:
        """The window's finisher of a calibration job."""
        self.show_outcome(outcome, folder)

    def show_outcome(self, outcome, folder) -> None:
        """A finished registration: residual map on the scan, pose, uncertainty."""
        self.outcome = outcome
        self.pose_path = Path(folder) / "pose.json"
        r = outcome.residual_mm
        ok = np.isfinite(r)
        self.summary.setText(pose_text(outcome.result) + f"\nscan points shown: {len(r)}, "
                             f"{100 * ok.mean():.0f} % on the object or markers; residual p95 "
                             f"{np.percentile(r[ok], 95) if ok.any() else float('nan'):.2f} mm")
        self.w.viewport.set_scan(outcome.points_film, r, (outcome.model_vertices, outcome.model_faces))
        for b in (self.save_button, self.use_button):
            b.setEnabled(True)

    def save_pose(self, path: str | None = None) -> Path | None:
        if self.outcome is None:
            return None
        if path is None:
            path, _ = QFileDialog.getSaveFileName(self, "Save pose", "pose.json", "JSON (*.json)")
            if not path:
                return None
        try:
            out = write_pose_file(self.outcome.result, path)
        except InputError as exc:
            self.w.show_message("Cannot save the pose", exc.one_line())
            return None
        self.pose_path = out
        self.w.log(f"pose written: {out}")
        return out

    def use_pose(self) -> bool:
        if self.pose_path is None or not self.pose_path.is_file():
            return False
        self.w.hydro_panel.set_pose_file(str(self.pose_path))
        self.w.log(f"hydrographics pose: {self.pose_path}")
        return True
