"""The Vents tab of the Thermoforming workflow (thesis §4.4): the vents the vacuum
check forms with, placed on the mold in the viewport. The panel builds its widgets,
its menu actions and their enabling rule; the edits are the window's undoable ones."""
from __future__ import annotations

from pathlib import Path

from PySide6.QtGui import QAction, QKeySequence
from PySide6.QtWidgets import QHBoxLayout, QLabel, QListWidget, QPushButton, QVBoxLayout, QWidget


class VentPanel(QWidget):
    """The vent editor: edit mode (clicks on the mold add vents, drags move them), the
    vents' list, delete, re-run the vacuum check with them, export the vented mold; its
    menu actions (edit_actions) and its enabling rule (set_running)."""

    def __init__(self, window):
        super().__init__()
        self.w = window
        lay = QVBoxLayout(self)
        self.edit_mode = QPushButton("Edit vents (V)")
        self.edit_mode.setToolTip("Click the mold to add a vent, drag a vent to move it along the surface, "
                                  "Delete removes the selected one")
        self.edit_mode.setCheckable(True)
        self.edit_mode.toggled.connect(window.viewport.set_vent_mode)
        lay.addWidget(self.edit_mode)
        self.list = QListWidget()
        self.list.currentRowChanged.connect(self._selected)
        lay.addWidget(self.list, 1)
        row = QHBoxLayout()
        d = QPushButton("Delete")
        d.clicked.connect(self._delete)
        row.addWidget(d)
        self.check_button = QPushButton("Re-run vacuum check")
        self.check_button.clicked.connect(lambda: self.w.run_vacuum_check())
        row.addWidget(self.check_button)
        lay.addLayout(row)
        e = QPushButton("Export vented mold…")
        e.clicked.connect(lambda: self.w.export_vented_mold())
        lay.addWidget(e)
        self.status = QLabel("")
        self.status.setWordWrap(True)
        lay.addWidget(self.status)
        window.project.vents_changed.connect(self.refresh)
        window.project.results_changed.connect(self._results)
        self.refresh()

    def refresh(self):
        row = self.list.currentRow()
        self.list.blockSignals(True)
        self.list.clear()
        for i, p in enumerate(self.w.project.vents):
            self.list.addItem(f"vent {i + 1}: ({p[0]:.1f}, {p[1]:.1f}, {p[2]:.1f}) mm")
        if 0 <= row < self.list.count():
            self.list.setCurrentRow(row)
        self.list.blockSignals(False)
        self.w.viewport.set_vents(self.w.project.vents, self.list.currentRow())

    def _selected(self, row):
        self.w.viewport.set_vents(self.w.project.vents, row)

    def select(self, row):
        self.list.setCurrentRow(row)

    def _delete(self):
        self.w.delete_vent(self.list.currentRow())

    def _results(self):
        r = self.w.project.report
        if not r:
            self.status.setText("")
            return
        ap = r.get("air_pockets", {})
        sec = ap.get("second_pass") or ap.get("first_pass") or {}
        p = self.w.project
        used = ("vents file of the run: " + Path(p.results_vents_original or p.results_vents_file).name
                if p.results_vents_file is not None else "the run placed its vents itself")
        self.status.setText(f"air pockets: mode {ap.get('mode')}; trapped at end "
                            f"{sec.get('trapped_volume_at_end_mm3', 0) or 0:.2f} mm³; vents in the run: "
                            f"{r.get('vents', {}).get('count', 0)}; {used}")

    def edit_actions(self) -> list[QAction]:
        """The Edit menu's vent actions: toggle vent editing (V), delete the selected vent (Delete)."""
        toggle = QAction("Toggle vent editing", self)
        toggle.setShortcut(QKeySequence("V"))
        toggle.triggered.connect(lambda: self.edit_mode.toggle())
        delete = QAction("Delete selected vent", self)
        delete.setShortcut(QKeySequence(QKeySequence.Delete))
        delete.triggered.connect(self._delete)
        return [toggle, delete]

    def set_running(self, running: bool) -> None:
        """One job at a time: no vacuum check while a job runs."""
        self.check_button.setEnabled(not running)
