"""The main window, in the manner of Blender: 3D viewport in the centre,
workflow panel (Thermoforming / Hydrographics / Drops) and properties on the
sides, log and progress at the bottom; every panel is a dock; layout, theme
and recent files are remembered (QSettings)."""
from __future__ import annotations

import dataclasses
import json
import os
import shutil
import tempfile
import time
import uuid
from pathlib import Path

import numpy as np
from PySide6.QtCore import QByteArray, QSettings, QSize, QStandardPaths, Qt, QTimer
from PySide6.QtGui import QAction, QActionGroup, QIcon, QKeySequence, QUndoStack
from PySide6.QtWidgets import (QApplication, QDockWidget, QFileDialog, QFrame, QLabel, QMainWindow, QMessageBox,
                               QProgressBar, QPushButton, QScrollArea, QStackedWidget, QTabWidget, QToolBar)

from fabsim.app.gui import theme
from fabsim.app.gui import undo
from fabsim.app.gui.panels import AllSettingsPanel, size_text, ArtistPanel, DirectionsPanel, DropsPanel, HydroPanel, ImportPanel, LogPanel, PatternPanel, PlotPanel, ThermoformPanel
from fabsim.app.gui.vent_panel import VentPanel
from fabsim.app.gui.calibration_panel import CalibrationPanel
from fabsim.app.gui.device_panel import ESTOP_STYLE, DevicePanel
from fabsim.app.workbench.project import DirectionChoice, Placement, Project, ProjectError
from fabsim.app.workbench.runs import (direction_choice_run, drops_run, hydrographics_run, multi_immersion_inputs,
                                       multi_immersion_run, thermoforming_run)
from fabsim.app.gui.viewport import make_viewport
from fabsim.app.gui.worker import PipelineWorker
from fabsim.app.gui.bench_plot import load_bench_series, make_bench_panel
from fabsim.app.gui.printing import export_pdf, page_too_small, preview_dialog, print_dialog
from fabsim.app.workbench.scrubber import face_fields, StepScrubber
from fabsim.sim.thermoforming.undercut import undercut_map
from fabsim.resources import RESOURCES_DIR
from fabsim.sim.droplets.inputs import DropletInputs
from fabsim.sim.errors import FabsimError, InputError
from fabsim.sim.hydrographics.inputs import HydrographInputs
from fabsim.sim.hydrographics.multi_immersion_report import regions_text
from fabsim.sim.hydrographics.placement import placed_pose
from fabsim.sim.model_io import MESH_SUFFIXES, resolve_up, rotation_xyz, up_matrix
from fabsim.sim.ply_io import read_ply_fields
from fabsim.sim.thermoforming.mold_sdf import mold_bvh
from fabsim.sim.thermoforming.vents import read_vents_json, vented_mold, VentSizes

AUTOSAVE_INTERVAL_MS = 120_000
MAX_RECENT = 8
_LIVE_SESSIONS: set[str] = set()


def state_dir() -> Path:
    """Settings and autosaves: $FABSIM_GUI_STATE_DIR, else the platform's app-data folder."""
    env = os.environ.get("FABSIM_GUI_STATE_DIR")
    if env:
        d = Path(env)
    else:
        d = Path(QStandardPaths.writableLocation(QStandardPaths.AppDataLocation) or Path.home() / ".fabsim") / "fabsim"
    d.mkdir(parents=True, exist_ok=True)
    return d


def settings() -> QSettings:
    return QSettings(str(state_dir() / "fabsim-gui.ini"), QSettings.IniFormat)


def autosave_dir() -> Path:
    d = state_dir() / "autosave"
    d.mkdir(parents=True, exist_ok=True)
    return d


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def recovery_candidates() -> list[Path]:
    """Autosaves left by sessions that did not end cleanly (their process is
    gone, or in this process a session no longer alive)."""
    out = []
    for f in sorted(autosave_dir().glob("*.fabsim")):
        meta = f.with_suffix(".json")
        try:
            info = json.loads(meta.read_text())
        except (OSError, json.JSONDecodeError):
            continue
        pid, sid = int(info.get("pid", -1)), info.get("session")
        if sid in _LIVE_SESSIONS:
            continue
        if pid == os.getpid() or not _pid_alive(pid):
            out.append(f)
    return out


def _scrolled(widget):
    """A tall panel in a dock: it scrolls instead of stretching the dock."""
    sa = QScrollArea()
    sa.setWidget(widget)
    sa.setWidgetResizable(True)
    return sa


class _VerticalScroll(QScrollArea):
    """Scrolls up and down only: as wide as its panel (and the scroll bar), a few lines tall at least."""

    def minimumSizeHint(self):
        inner = self.widget().minimumSizeHint()
        bar = self.verticalScrollBar().sizeHint().width()
        return QSize(inner.width() + bar + 2 * self.frameWidth(), min(inner.height(), 120))


def _scrolled_vertically(widget):
    """A panel in a dock that scrolls up and down when the dock is shorter than the
    panel, never sideways: its minimum width is the panel's (the dock column keeps
    the panel's width), its minimum height a few lines. Without it the docks'
    panels summed to a minimum window height of ~920 px (no 1280x800 screen)."""
    sa = _VerticalScroll()
    sa.setFrameShape(QFrame.NoFrame)
    sa.setHorizontalScrollBarPolicy(Qt.ScrollBarAlwaysOff)
    sa.setWidget(widget)
    sa.setWidgetResizable(True)
    return sa


def redo_keys() -> list[QKeySequence]:
    """Redo's keys: the platform's, Ctrl+Shift+Z and Ctrl+Y, each once (the platform's
    Redo is one of them on Linux: a key on two shortcuts of the window is ambiguous
    and neither fires)."""
    keys: list[QKeySequence] = []
    for k in (*QKeySequence.keyBindings(QKeySequence.Redo), QKeySequence("Ctrl+Shift+Z"), QKeySequence("Ctrl+Y")):
        if not k.isEmpty() and k not in keys:
            keys.append(k)
    return keys


class MainWindow(QMainWindow):
    """The window composes the panels (each builds its own widgets), docks them, and
    owns what they share: the project, the undo stack, the worker of the one running
    job, the menus and the status bar."""

    TAB_GROUPS = (("plots", "artist", "log", "bench"), ("pattern", "devices", "calibration"))

    def __init__(self, restore_layout: bool = True):
        super().__init__()
        self._init_session()
        self._init_frame()
        self._make_viewport()
        self._make_panels()
        self._make_docks()
        self._make_status_bar()
        self._make_actions()
        self._connect_project()
        self._start_autosave()
        self._restore_settings(restore_layout)
        self._update_title()
        self.log("fabsim ready")

    # ------------------------------------------------------------------ setup
    def _init_session(self) -> None:
        """The project, its undo stack, this session's id (autosave) and run folders."""
        self.project = Project()
        self.undo_stack = QUndoStack(self)
        self.session_id = uuid.uuid4().hex
        _LIVE_SESSIONS.add(self.session_id)
        self.worker: PipelineWorker | None = None
        self.job_kind = None
        self.last_run_dir: Path | None = None   # the folder of the last job that finished
        self.run_root = Path(tempfile.mkdtemp(prefix="fabsim-gui-runs-"))
        self._run_counter = 0
        self.messages: list[tuple[str, str]] = []   # (title, text) of every message shown
        self.scrubber = None       # app/scrubber.StepScrubber of the shown run (None: no per-step positions)
        self.final_sheet = None    # (x, faces, fields) of the shown run's formed sheet
        self.message_box: QMessageBox | None = None
        self.dark = True
        # what a finished job of each kind does with its (folder, report, extra) (_on_done)
        self.job_finishers = {"thermoforming": self._thermoforming_done, "vacuum check": self._thermoforming_done,
                              "hydrographics": self._hydrographics_done, "multi-immersion": self._multi_immersion_done,
                              "direction choice": self._apply_direction_choice, "drops": self._drops_done}

    def _init_frame(self) -> None:
        self.setWindowTitle("fabsim")
        self.setWindowIcon(QIcon(str(RESOURCES_DIR / "icons" / "fabsim.svg")))
        self.resize(1400, 900)
        self.setDockNestingEnabled(True)
        self.setAcceptDrops(True)

    def _make_viewport(self) -> None:
        """The centre: the 3D viewport (its picks and drags become undoable edits), or
        the Drops workflow's live view when it is open."""
        self.viewport = make_viewport(self)
        self.centre = QStackedWidget()
        self.centre.addWidget(self.viewport)
        self.setCentralWidget(self.centre)
        vs = self.viewport.signals
        vs.surface_clicked.connect(self.add_vent)
        vs.vent_dragged.connect(lambda i, p: self.project.move_vent(i, p))
        vs.vent_drag_finished.connect(self._vent_moved)
        vs.vent_selected.connect(lambda i: self.vent_panel.select(i))
        vs.direction_added.connect(self.add_direction)
        vs.direction_dragged.connect(lambda i, d: self.project.set_direction(i, d))
        vs.direction_drag_finished.connect(
            lambda i, old, new: self.undo_stack.push(undo.set_direction(self.project, i, new, old=old)))

    def _make_panels(self) -> None:
        """Every panel (each builds its own widgets and actions), and the workflow
        stack: one page per workflow (Thermoforming, Hydrographics, Drops)."""
        self.log_panel = LogPanel()
        self.import_panel = ImportPanel(self)
        self.thermo_panel = ThermoformPanel(self)
        self.vent_panel = VentPanel(self)
        self.hydro_panel = HydroPanel(self)
        self.directions_panel = DirectionsPanel(self)
        self.drops_panel = DropsPanel(self)
        self.pattern_panel = PatternPanel(self)
        self.plot_panel = PlotPanel(self)
        self.artist_panel = ArtistPanel(self)
        self.device_panel = DevicePanel(self)
        self.calibration_panel = CalibrationPanel(self)
        self.job_finishers["calibration"] = self.calibration_panel.job_done
        self.bench_panel = make_bench_panel(self)
        self.workflow_stack = QStackedWidget()
        t = QTabWidget()
        t.addTab(self.thermo_panel, "Simulation")
        t.addTab(self.vent_panel, "Vents")
        self.all_settings_panel = AllSettingsPanel(self)
        t.addTab(self.all_settings_panel, "All inputs")
        self.workflow_stack.addWidget(t)
        h = QTabWidget()
        h.addTab(self.hydro_panel, "Simulation")
        h.addTab(_scrolled(self.directions_panel), "Directions")  # tall: it scrolls, nothing is clipped
        self.workflow_stack.addWidget(h)
        self.workflow_stack.addWidget(self.drops_panel)

    def _make_docks(self) -> None:
        """Every panel in a dock (the tall ones scroll vertically: the window fits a
        1280x800 screen); the first tab group now, the second after the first show."""
        self.docks = {}
        self._dock("workflow", "Workflow", _scrolled_vertically(self.workflow_stack), Qt.LeftDockWidgetArea)
        self._dock("properties", "Model", _scrolled_vertically(self.import_panel), Qt.RightDockWidgetArea)
        self._dock("pattern", "Pattern", _scrolled_vertically(self.pattern_panel), Qt.RightDockWidgetArea)
        self._dock("plots", "Residuals", self.plot_panel, Qt.BottomDockWidgetArea)
        self._dock("artist", "Artist preview", _scrolled_vertically(self.artist_panel), Qt.BottomDockWidgetArea)
        self._dock("log", "Log", self.log_panel, Qt.BottomDockWidgetArea)
        self._dock("devices", "Devices", _scrolled(self.device_panel), Qt.RightDockWidgetArea)
        self._dock("calibration", "Calibration", _scrolled(self.calibration_panel), Qt.RightDockWidgetArea)
        self._dock("bench", "Error vs run time", self.bench_panel, Qt.BottomDockWidgetArea)
        self._tab_group(self.TAB_GROUPS[0])   # the second group after the first show (_default_dock_sizes)
        self._default_sizes_pending = True

    def _make_status_bar(self) -> None:
        """The running job's progress, its message, Pause and Cancel."""
        self.progress = QProgressBar()
        self.progress.setRange(0, 1000)
        self.progress.setMaximumWidth(320)
        self.progress_label = QLabel("ready")
        self.cancel_button = QPushButton("Cancel")
        self.cancel_button.setEnabled(False)
        self.cancel_button.clicked.connect(self.cancel_job)
        self.pause_button = QPushButton("Pause")
        self.pause_button.setCheckable(True)
        self.pause_button.setEnabled(False)
        self.pause_button.toggled.connect(self.pause_job)
        sb = self.statusBar()
        sb.addWidget(self.progress_label, 1)
        sb.addPermanentWidget(self.progress)
        sb.addPermanentWidget(self.pause_button)
        sb.addPermanentWidget(self.cancel_button)

    def _connect_project(self) -> None:
        p = self.project
        p.changed.connect(self._update_title)
        p.model_changed.connect(self._model_changed)
        p.results_changed.connect(self._results_changed)
        p.workflow_changed.connect(self._workflow_changed)
        p.directions_changed.connect(self._directions_edited)
        p.hydro_results_changed.connect(self._hydro_results_changed)

    def _start_autosave(self) -> None:
        self.autosave_timer = QTimer(self)
        self.autosave_timer.setInterval(AUTOSAVE_INTERVAL_MS)
        self.autosave_timer.timeout.connect(self.autosave_now)
        self.autosave_timer.start()

    def _restore_settings(self, restore_layout: bool) -> None:
        """The remembered theme, and (restore_layout) window geometry and dock layout."""
        s = settings()
        self.set_theme(s.value("theme", "dark") == "dark")
        if restore_layout:
            geo, st = s.value("geometry"), s.value("state")
            if isinstance(geo, QByteArray):
                self.restoreGeometry(geo)
            if isinstance(st, QByteArray):
                self.restoreState(st)
                self._default_sizes_pending = False
                self.safety_toolbar.show()  # whatever an older layout said

    def showEvent(self, ev):
        super().showEvent(ev)
        if self._default_sizes_pending:  # first show without a remembered layout: the viewport gets the room
            self._default_sizes_pending = False
            QTimer.singleShot(0, self._default_dock_sizes)

    def resize(self, *size):
        """As QWidget.resize; the size is kept for the first show's default layout."""
        self._wanted_size = (size[0].width(), size[0].height()) if len(size) == 1 else tuple(size)
        super().resize(*size)

    def _tab_group(self, group):
        for k in group[1:]:
            self.tabifyDockWidget(self.docks[group[0]], self.docks[k])
        self.docks[group[0]].raise_()

    def _default_dock_sizes(self):
        """The default layout (no remembered one) once shown: the second tab group (a
        second group tabified before the first show leaves a stale duplicate tab bar
        drawn over the window, Qt 6; after the show, or from a restored state, none),
        and the viewport given the room."""
        self._tab_group(self.TAB_GROUPS[1])
        if getattr(self, "_wanted_size", None) is not None and not self.isMaximized():
            super().resize(*self._wanted_size)  # the untabbed column had grown the window
        self.resizeDocks([self.docks["log"]], [170], Qt.Vertical)
        # the Pattern panel whole (its buttons in sight); on a small screen the
        # Model panel above it scrolls
        self.resizeDocks([self.docks["properties"], self.docks["pattern"]],
                         [self.import_panel.minimumSizeHint().height(), self.pattern_panel.minimumSizeHint().height()],
                         Qt.Vertical)
        self.resizeDocks([self.docks["workflow"], self.docks["properties"]], [300, 320], Qt.Horizontal)

    def _dock(self, key, title, widget, area):
        d = QDockWidget(title, self)
        d.setObjectName(f"dock_{key}")
        d.setWidget(widget)
        self.addDockWidget(area, d)
        self.docks[key] = d
        return d

    def _action(self, menu, text, slot, shortcut=None, checkable=False):
        a = QAction(text, self)
        if shortcut:
            a.setShortcut(QKeySequence(shortcut))
        a.setCheckable(checkable)
        a.triggered.connect(slot)
        menu.addAction(a)
        self.addAction(a)
        return a

    def _make_actions(self):
        mb = self.menuBar()
        self._file_menu(mb.addMenu("&File"))
        self._edit_menu(mb.addMenu("&Edit"))
        self._view_menu(mb.addMenu("&View"))
        self._run_menu(mb.addMenu("&Run"))
        self._workflow_toolbar()
        self._safety_toolbar()
        self._refresh_recent()

    def _file_menu(self, f) -> None:
        self._action(f, "&New project", self.new_project, QKeySequence.New)
        self._action(f, "&Open project…", self.open_dialog, QKeySequence.Open)
        self.recent_menu = f.addMenu("Open &recent")
        self._action(f, "&Save project", self.save, QKeySequence.Save)
        self._action(f, "Save project &as…", self.save_as_dialog, QKeySequence.SaveAs)
        f.addSeparator()
        self._action(f, "&Import model…", self.import_panel._browse_model, "Ctrl+I")
        self._action(f, "Export vented mold…", self.export_vented_mold)
        self._action(f, "Export pattern &PDF…", self.export_pdf, "Ctrl+E")
        self._action(f, "&Print pattern at 100 %…", self.print_pattern, QKeySequence.Print)
        self._action(f, "Print pre&view…", self.print_preview, "Ctrl+Shift+P")
        self._action(f, "Load &bench.json…", lambda: self.load_bench())
        f.addSeparator()
        self._action(f, "&Quit", self.close, QKeySequence.Quit)

    def _edit_menu(self, e) -> None:
        ua = self.undo_stack.createUndoAction(self, "&Undo")
        ua.setShortcut(QKeySequence.Undo)
        ra = self.undo_stack.createRedoAction(self, "&Redo")
        ra.setShortcuts(redo_keys())
        e.addAction(ua)
        e.addAction(ra)
        self.addAction(ua)
        self.addAction(ra)
        for a in self.vent_panel.edit_actions():  # the panel's own actions, in the window's menu
            e.addAction(a)
            self.addAction(a)

    def _view_menu(self, v) -> None:
        self._action(v, "Reset camera", self.viewport.reset_camera, "Home")
        self.theme_action = self._action(v, "Dark theme", lambda on: self.set_theme(on), "Ctrl+T", checkable=True)
        v.addSeparator()
        for d in self.docks.values():
            v.addAction(d.toggleViewAction())

    def _run_menu(self, r) -> None:
        self._action(r, "Run", self.run_current, "F5")
        self._action(r, "Re-run vacuum check", self.run_vacuum_check, "F6")
        self._action(r, "Pause / resume", lambda: self.pause_button.toggle() if self.is_running() else None, "F7")
        self._action(r, "Cancel", self.cancel_job, "Esc")

    def _workflow_toolbar(self) -> None:
        """The workflow selector: Thermoforming / Hydrographics / Drops (Ctrl+1..3)."""
        tb = QToolBar("Workflow")
        tb.setObjectName("toolbar_workflow")
        self.addToolBar(tb)
        group = QActionGroup(self)
        self.workflow_actions = {}
        for i, (key, text) in enumerate((("thermoforming", "Thermoforming"), ("hydrographics", "Hydrographics"),
                                         ("drops", "Drops"))):
            a = QAction(text, self)
            a.setCheckable(True)
            a.setShortcut(QKeySequence(f"Ctrl+{i + 1}"))
            a.triggered.connect(lambda _=False, k=key: self.project.set_workflow(k))
            group.addAction(a)
            tb.addAction(a)
            self.addAction(a)  # the window's: its key works with the toolbar hidden or its button in the overflow
            self.workflow_actions[key] = a
        self.workflow_actions["thermoforming"].setChecked(True)

    def _safety_toolbar(self) -> None:
        """The emergency stop: always visible, whatever panel is shown (devices/jobs' safe stop)."""
        stb = QToolBar("Safety")
        stb.setObjectName("toolbar_safety")
        stb.setMovable(False)
        stb.toggleViewAction().setEnabled(False)  # it cannot be hidden
        self.addToolBar(stb)
        self.safety_toolbar = stb
        self.estop_action = self.device_panel.estop_action  # the Devices panel's own action
        stb.addAction(self.estop_action)
        self.addAction(self.estop_action)
        self.estop_button = stb.widgetForAction(self.estop_action)
        self.estop_button.setStyleSheet(ESTOP_STYLE)

    # ------------------------------------------------------------------ messages and log
    def log(self, text: str):
        self.log_panel.log(f"[{time.strftime('%H:%M:%S')}] {text}")

    def show_message(self, title: str, text: str, icon=QMessageBox.Warning):
        """A window-modal, non-blocking message (tests read self.messages)."""
        self.messages.append((title, text))
        self.log(f"{title}: {text}")
        box = QMessageBox(icon, title, text, QMessageBox.Ok, self)
        box.setWindowModality(Qt.WindowModal)
        box.open()
        self.message_box = box

    def emergency_stop(self):
        """Stop the devices now (app/device_control.DeviceController.estop)."""
        self.device_panel.controller.estop()
        self.log("EMERGENCY STOP pressed")

    def set_theme(self, dark: bool):
        self.dark = bool(dark)
        theme.apply(QApplication.instance(), self.dark)
        self.viewport.set_theme(self.dark)
        for plot in (self.plot_panel.plot, getattr(self.bench_panel, "plot", None)):
            if plot is not None:
                theme.style_plot(plot, self.dark)
        if hasattr(self, "theme_action"):
            self.theme_action.blockSignals(True)
            self.theme_action.setChecked(self.dark)
            self.theme_action.blockSignals(False)
        settings().setValue("theme", "dark" if self.dark else "light")

    def _update_title(self):
        p = self.project
        self.setWindowTitle(f"{p.name}{' *' if p.dirty else ''} — fabsim")

    # ------------------------------------------------------------------ model
    def _busy(self, what: str) -> bool:
        """True (and a message) while a simulation runs: its results belong to the current model."""
        if self.is_running():
            self.show_message(what, "A simulation is running; wait for it or cancel it (Esc) first.")
            return True
        return False

    def import_model(self, path: str, texture: str | None = None, placement: Placement | None = None) -> bool:
        if self._busy("Import model"):
            return False
        if not path:
            self.show_message("Import model", "Choose a model file first.")
            return False

        QApplication.setOverrideCursor(Qt.WaitCursor)
        try:
            self.project.load_model(path, texture, placement or Placement())
        except FabsimError as exc:
            self.show_message("Cannot load the model", exc.one_line())
            self.import_panel.refresh()
            return False
        except Exception as exc:  # anything else the readers throw
            self.show_message("Cannot load the model", f"{path}: {exc}")
            self.import_panel.refresh()
            return False
        finally:
            QApplication.restoreOverrideCursor()
        self.undo_stack.clear()  # earlier edits referred to the previous model
        self.log(f"model loaded: {path}")
        return True

    def change_placement(self, placement: Placement, texture: str | None = "") -> bool:
        """Place the model anew (one undoable step); texture: the texture file to
        form it with, None for the model's own, "" (default) the current one."""
        if self.project.model_path is None or self._busy("Placement"):
            return False
        p = self.project
        texture = p.texture_path if texture == "" else texture
        old = (p.placement, p.texture_path)
        try:
            p.load_model(p.model_path, texture, placement)
        except FabsimError as exc:
            self.show_message("Cannot place the model", exc.one_line())
            self.import_panel.refresh()
            return False
        self.undo_stack.push(undo.SetPlacement(p, old, (placement, texture), applied=True))
        if texture != old[1]:
            self.log(f"texture: {p.original_of(texture) or 'the model’s own'}")
        return True

    def set_setting(self, name, value):
        self.undo_stack.push(undo.SetSetting(self.project, name, value))

    def _model_changed(self):
        self.viewport.set_mold(self.project.mold)
        self.viewport.set_vents(self.project.vents)
        self.viewport.set_directions(self.project.directions)
        if self.thermo_panel.show_undercut.isChecked():
            self.show_undercut(True)

    def show_undercut(self, on: bool) -> None:
        """The placed mold coloured by its undercut (sim/thermoforming/undercut.py): a
        function of the placement alone, so it shows before any run."""
        mold = self.project.mold
        if not on or mold is None:
            self.viewport.set_undercut(None)
            return
        self.viewport.set_undercut(undercut_map(mold.vertices, mold.faces).face_undercut)

    # ------------------------------------------------------------------ vents
    def add_vent(self, position):
        self.undo_stack.push(undo.add_vent(self.project, position))
        self.vent_panel.select(len(self.project.vents) - 1)

    def move_vent(self, index: int, position):
        old = self.project.vents[index].copy()
        self.undo_stack.push(undo.move_vent(self.project, index, old, position))

    def _vent_moved(self, index, old, new):
        self.undo_stack.push(undo.move_vent(self.project, index, old, new))

    def delete_vent(self, index: int):
        if 0 <= index < len(self.project.vents):
            self.undo_stack.push(undo.delete_vent(self.project, index))

    def add_direction(self, d):
        self.undo_stack.push(undo.add_direction(self.project, d))

    def set_direction(self, i, d):
        self.undo_stack.push(undo.set_direction(self.project, i, d))

    def delete_direction(self, i):
        self.undo_stack.push(undo.delete_direction(self.project, i))

    def choose_directions_automatically(self, n: int, candidates: int = 12) -> bool:
        """n dipping directions and their order from sim/auto_directions.choose_directions
        (fast Stokes dips of the candidates, exact subset search), in the worker; the
        result replaces the project's directions (one undoable step) and colours each
        face of the model by the dip that prints it. The directions are relative to the
        model as placed (up axis, then rotation), as multi-immersion takes them."""
        p = self.project
        if p.model_path is None or p.mold is None:
            self.show_message("Choose directions", "Load a model first.")
            return False
        path, units, scale, cut = p.model_path, p.placement.units, float(p.placement.scale), p.placement.base_cut
        frame = rotation_xyz(p.placement.rotate_deg) @ up_matrix(resolve_up(path, p.placement.up))
        return self.start_pipeline("direction choice", lambda inputs, out, progress, cancel: direction_choice_run(
            path, n, candidates, units, scale, out, progress, cancel, base_cut=cut, frame=frame))

    def run_multi_immersion(self) -> bool:
        """The project's directions through sim/multi_immersion (segmentation, seam
        weights, one full run and pattern per dip) in the worker; regions coloured in
        the viewport and one pattern thumbnail per dip."""
        p = self.project
        if p.model_path is None or p.mold is None:
            self.show_message("Multi-immersion", "Load a model first.")
            return False
        if not p.directions:
            self.show_message("Multi-immersion", "Add dipping directions first (or Choose automatically).")
            return False
        # the directions are relative to the placed model (up axis, then the Model panel's rotation)
        dp = self.directions_panel
        return self.start_pipeline("multi-immersion", multi_immersion_run, lambda: multi_immersion_inputs(
            self._hydrograph_inputs(), p.directions, dp.mi_model.currentText(),
            rotate_deg=tuple(float(a) for a in p.placement.rotate_deg), seam_cost_mm=dp.mi_seam_cost.value(),
            min_region_area_mm2=dp.mi_min_area.value()))

    def _hydro_results_changed(self):
        """The hydrographics runs' results (a finished run, or a project opened): the
        single dip's summary and dip report, the multi-immersion thumbnails, summary
        and regions (while the project's directions are the run's)."""
        p = self.project
        hp = self.hydro_panel
        if p.hydro_results_dir is None:
            hp.summary.setText("")
        else:
            pat = (p.hydro_report or {}).get("pattern", {})
            px = pat.get("pixels")  # the report's pixels are (rows, columns); width × height here
            px = list(reversed(px)) if isinstance(px, list) else px
            hp.summary.setText(f"pattern {size_text(px, ' px')}, "
                               f"{size_text(pat.get('physical_size_mm'), ' mm')}; results in {p.hydro_results_dir}")
            rp = Path(p.hydro_results_dir) / "report.json"
            if rp.is_file():
                self.device_panel.set_report(rp)  # the dip follows this run
            self.artist_panel.show_folder(p.hydro_results_dir)  # its side_by_side.png, the last run's
        dp = self.directions_panel
        run, choice = p.multi, p.direction_choice
        dp.auto_summary.setText("" if choice is None else choice.summary)
        if run is None:
            dp.show_patterns([])
            dp.mi_summary.setText("")
        else:
            files = run.pattern_files()
            dp.show_patterns(files)
            region = run.face_region()
            txt = f"{len(files)} pattern(s), one per dip with a region"
            if region is not None:
                txt += f"; {100 * float(np.mean(region < 0)):.1f} % of the faces no dip reaches (black)"
            regions = regions_text(((run.report or {}).get("segmentation") or {}).get("regions"))
            dp.mi_summary.setText(f"{txt}; {regions + '; ' if regions else ''}results in {run.folder}")
        # the faces coloured by the result made for the current directions (the run's segmentation
        # before the choice's estimate), else as loaded
        shown = False
        for res in (run, choice):
            region = None if res is None or not res.made_with(p.directions) else res.face_region()
            if region is not None and p.mold is not None and len(region) == len(p.mold.faces):
                self.viewport.set_regions(region)
                self._auto_directions = [np.asarray(d, float).copy() for d in p.directions]
                self._regions_shown = shown = True
                break
        if not shown and getattr(self, "_regions_shown", False):
            self._regions_shown = False
            self._auto_directions = None
            self.viewport.set_regions(None)
        self._show_pattern()

    def _apply_direction_choice(self, folder, report, choice):
        """A finished automatic choice: it replaces the project's directions (one undoable
        step), colours the faces by the dip that prints them and is kept by the project."""
        p = self.project
        self._auto_directions = None
        self.undo_stack.beginMacro("choose directions automatically")
        for i in reversed(range(len(p.directions))):
            self.undo_stack.push(undo.delete_direction(p, i))
        for d in choice.directions:
            self.undo_stack.push(undo.add_direction(p, d))
        self.undo_stack.endMacro()
        self._auto_directions = [np.asarray(d, float).copy() for d in p.directions]
        region = np.asarray(choice.region)
        if p.mold is not None and len(region) == len(p.mold.faces):
            self.viewport.set_regions(region)
            self._regions_shown = True
        labels = [choice.labels[i] for i in choice.candidate_indices]
        ch = (choice.report or {}).get("chosen", {})
        cov = ch.get("coverage")
        worst = ch.get("worst_stretch")
        summary = (f"dips in order: {', '.join(labels)}; " + (f"coverage {100 * cov:.1f} % of the reachable surface, "
                                                             if cov is not None else "")
                   + (f"worst σ1 {worst:.3f}; " if worst is not None else "")
                   + f"{100 * float(np.mean(region < 0)):.1f} % of the faces no chosen dip prints (black)")
        self.directions_panel.auto_summary.setText(summary)
        if folder is not None:  # the project keeps it (saved, shown again on reopen)
            p.set_direction_choice(DirectionChoice(Path(folder), choice.report or {},
                                                   [np.asarray(d, float).copy() for d in p.directions], summary))

    def _directions_edited(self):
        """Regions belong to the automatic choice or the multi-immersion run: a manual
        edit clears them; back at the run's directions (undo) its regions come back."""
        auto = getattr(self, "_auto_directions", None)
        cur = self.project.directions
        if auto is not None and (len(cur) != len(auto) or any(not np.allclose(a, b) for a, b in zip(cur, auto))):
            self._auto_directions = None
            self._regions_shown = False
            self.viewport.set_regions(None)
        p = self.project
        if getattr(self, "_auto_directions", None) is None and any(
                r is not None and r.made_with(cur) for r in (p.multi, p.direction_choice)):
            self._hydro_results_changed()

    def export_vented_mold(self, path: str | None = None) -> Path | None:
        """The placed mold with the project's vents drilled (sim.vents.vented_mold), as STL or 3MF."""
        p = self.project
        if p.mold is None or not p.vents:
            self.show_message("Export vented mold", "Load a model and place at least one vent first.")
            return None
        if path is None:
            path, _ = QFileDialog.getSaveFileName(self, "Export vented mold", "mold_vented.stl",
                                                  "STL (*.stl);;3MF (*.3mf)")
            if not path:
                return None
        import trimesh

        try:
            with tempfile.TemporaryDirectory() as d:
                vf = p.write_vents_file(Path(d) / "vents.json")
                vents = read_vents_json(vf, p.mold, mold_bvh(p.mold.vertices, p.mold.faces))
            sizes = VentSizes(p.setting("vent_surface_diameter_mm"), p.setting("vent_surface_depth_mm"),
                              p.setting("vent_channel_diameter_mm"))
            v, f, stats = vented_mold(p.mold, vents, sizes)
            trimesh.Trimesh(v, f, process=False).export(path)
        except FabsimError as exc:
            self.show_message("Cannot export the vented mold", exc.one_line())
            return None
        self.log(f"vented mold written: {path} ({stats['vents_cut']} vents, genus {stats['genus']})")
        return Path(path)

    # ------------------------------------------------------------------ jobs
    def run_current(self) -> bool:
        wf = self.project.workflow
        if wf == "thermoforming":
            return self.run_thermoforming()
        if wf == "hydrographics":
            return self.run_hydrographics()
        return self.run_drops()

    def run_thermoforming(self, vents_file: str | None = None, kind: str = "thermoforming") -> bool:
        p = self.project
        if p.mold is None:
            self.show_message("Run thermoforming", "Load a model first.")
            return False
        return self.start_pipeline(kind, thermoforming_run, lambda: p.thermoform_inputs(vents_path=vents_file))

    def run_vacuum_check(self) -> bool:
        """Thermoform again with the edited vents open (vents_path = a temp vents JSON)."""
        p = self.project
        if p.mold is None:
            self.show_message("Vacuum check", "Load a model first.")
            return False
        vf = p.write_vents_file(self.run_root / f"vents-{self._run_counter + 1:03d}.json")
        return self.run_thermoforming(vents_file=str(vf), kind="vacuum check")

    def run_hydrographics(self) -> bool:
        p = self.project
        if p.model_path is None:
            self.show_message("Run hydrographics", "Load a model first.")
            return False
        return self.start_pipeline("hydrographics", hydrographics_run, self.single_dip_inputs)

    def single_dip_inputs(self) -> HydrographInputs:
        """The single dip: the Hydrographics panel's pose on the model as the Model panel
        places it (its rotation first). A calibration pose file places the file's own
        vertices, so with a rotated model it is refused (InputError), not half applied."""
        inp = self._hydrograph_inputs()
        rot = tuple(float(a) for a in self.project.placement.rotate_deg)
        if any(abs(a) > 1e-9 for a in rot):
            if inp.pose_file:
                raise InputError(inp.pose_file, "a calibration pose file places the model file itself: set the "
                                 "Model panel's rotation to 0 to dip with it")
            inp = dataclasses.replace(inp, pose=placed_pose(rot, inp.pose))
        return inp

    def _hydrograph_inputs(self) -> HydrographInputs:
        """The single dip of the project's model with the Hydrographics panel's settings."""
        p, hp = self.project, self.hydro_panel
        return HydrographInputs(model_path=p.model_path, texture_path=p.texture_path, units=p.placement.units,
                                scale=p.placement.scale, up=p.placement.up, base_cut=p.placement.base_cut,
                                dpi=hp.dpi.value(), pose=hp.pose(),
                                pose_file=hp.pose_file(), film_model=hp.model.currentText())

    def run_drops(self) -> bool:
        dp = self.drops_panel
        return self.start_pipeline("drops", drops_run, lambda: DropletInputs(scene=dp.scene.currentText(),
                                                                             frames=dp.frames.value()))

    def start_pipeline(self, kind: str, run, make_inputs=None) -> bool:
        """The one prologue of every job: build and check the inputs, give the job a
        fresh run folder, and run it in the worker thread with progress, pause and
        cancel; its end goes to self.job_finishers[kind] (_on_done).

        kind         the job's name: status line, log, messages, its finisher
        make_inputs  () -> the pipeline's inputs record (its validate() is called when
                     it has one), or None; a FabsimError or TypeError from either is
                     shown as "Bad settings" and nothing starts
        run          run(inputs, out_dir, progress, cancel) -> (report dict, extra), in
                     the worker: the pipeline writing into out_dir (app/workbench/runs.py)
        Returns True when the job started (False: a message says why not)."""
        try:
            inputs = None if make_inputs is None else make_inputs()
            if hasattr(inputs, "validate"):
                inputs.validate()
        except (FabsimError, TypeError) as exc:
            self.show_message("Bad settings", exc.one_line() if isinstance(exc, FabsimError) else str(exc))
            return False
        out = self._next_run_dir()

        def job(progress, cancel):
            report, extra = run(inputs, out, progress, cancel)
            return kind, out, report, extra

        return self._start(kind, job)

    def _next_run_dir(self) -> Path:
        self._run_counter += 1
        return self.run_root / f"run-{self._run_counter:03d}"

    def _start(self, kind: str, job) -> bool:
        if self.worker is not None and self.worker.isRunning():
            self.show_message("Busy", "A simulation is already running; cancel it first.")
            return False
        self.job_kind = kind
        self.worker = w = PipelineWorker(job, kind, self)
        w.progressed.connect(self._on_progress)
        w.succeeded.connect(self._on_done)
        w.failed.connect(self._on_failed)
        w.cancelled.connect(self._on_cancelled)
        w.finished.connect(lambda: self._set_running(False))
        self._set_running(True)
        self.progress.setValue(0)
        self.progress_label.setText(f"{kind}: starting")
        self.log(f"{kind}: started")
        self._t_start = time.perf_counter()
        w.start()
        return True

    def _set_running(self, running):
        """While a job runs: Cancel and Pause on, every panel's run buttons off."""
        self.cancel_button.setEnabled(running)
        self.pause_button.setEnabled(running)
        if not running:
            self.pause_button.blockSignals(True)
            self.pause_button.setChecked(False)
            self.pause_button.blockSignals(False)
        self.thermo_panel.set_running(running)
        self.calibration_panel.set_running(running)
        self.vent_panel.set_running(running)
        for b in (self.hydro_panel.run_button, self.drops_panel.run_button,
                  self.directions_panel.auto_button, self.directions_panel.mi_run):
            b.setEnabled(not running)

    def is_running(self) -> bool:
        return self.worker is not None and self.worker.isRunning()

    def pause_job(self, paused: bool):
        if not self.is_running():
            return
        if paused:
            self.worker.pause()
            self.progress_label.setText(f"{self.job_kind}: paused")
            self.log(f"{self.job_kind}: paused")
        else:
            self.worker.resume()
            self.log(f"{self.job_kind}: resumed")

    def cancel_job(self):
        if self.is_running():
            self.worker.cancel()
            self.progress_label.setText(f"{self.job_kind}: cancelling…")

    def _on_progress(self, f, msg):
        self.progress.setValue(int(1000 * max(0.0, min(1.0, f))))
        self.progress_label.setText(f"{self.job_kind}: {msg}")

    def _on_failed(self, msg):
        self.progress_label.setText(f"{self.job_kind}: failed")
        self.show_message(f"{self.job_kind} failed", msg)

    def _on_cancelled(self):
        self.progress.setValue(0)
        self.progress_label.setText(f"{self.job_kind}: cancelled")
        self.log(f"{self.job_kind}: cancelled after {time.perf_counter() - self._t_start:.1f} s; nothing kept")

    def _on_done(self, out):
        """A job's (kind, folder, report, extra): its finisher, then the report's warnings."""
        kind, folder, report, extra = out
        self.progress.setValue(1000)
        self.progress_label.setText(f"{kind}: done in {time.perf_counter() - self._t_start:.1f} s")
        self.last_run_dir = None if folder is None else Path(folder)
        self.job_finishers[kind](folder, report, extra)
        for wmsg in report.get("warnings", [])[:5]:
            self.log(f"warning: {wmsg}")
        self.log(f"{kind}: done" + (f"; results in {folder}" if folder is not None else ""))

    def _thermoforming_done(self, folder, report, extra) -> None:
        self.project.set_results(folder, report, vents_original=(extra or {}).get("vents_file"))

    def _hydrographics_done(self, folder, report, extra) -> None:
        self.project.set_hydro_results(folder, report)

    def _multi_immersion_done(self, folder, report, run) -> None:
        self.project.set_multi_immersion(run)

    def _drops_done(self, folder, report, mesh) -> None:
        """The run's final mesh in the viewport (the live view comes back by its button)."""
        self.log(f"drops: results in {folder}")
        if mesh is not None:
            V, F = mesh
            self.show_centre("viewport")
            self.viewport.set_sheet(V, F, {"height_mm": V[:, 2]})
            self.drops_panel.summary.setText(f"{len(V)} vertices at the end; results in {folder}")

    def show_step(self, i: int, last: bool = False) -> bool:
        """The step scrubber: the sheet's shape after step i (its own area stretch
        per triangle) in the viewport; the last step shows the final result with
        every field. False when the run kept no per-step positions."""
        if last and self.final_sheet is not None:
            self.viewport.set_sheet(*self.final_sheet)
            return True
        if self.scrubber is None or not (0 <= i < len(self.scrubber)):
            return False
        x, f, flds = self.scrubber.frame(i)
        self.viewport.set_sheet(x, f, flds)  # coloured by the chosen map when the step has it, else its stretch
        return True

    def _results_changed(self):
        p = self.project
        folder = p.results_dir
        self.scrubber = None
        self.final_sheet = None
        if folder is None:
            self.viewport.set_sheet(None, None, None)
            self._show_pattern()
            self.artist_panel.show_folder(None)
            return
        ply = Path(folder) / "formed_sheet.ply"

        self.scrubber = StepScrubber.open(folder, len((p.report or {}).get("steps", [])))
        self.final_sheet = None
        if ply.is_file():
            x, f, flds = read_ply_fields(ply)
            flds = {**flds, **face_fields(folder)}
            self.final_sheet = (x, f, flds)
            self.viewport.set_sheet(x, f, flds)
        self._show_pattern()
        self.artist_panel.show_folder(folder)

    # ------------------------------------------------------------------ printing
    def pattern_path(self) -> Path | None:
        """The pattern of the current workflow's last run (what the Pattern dock shows,
        prints and exports): the single dip's film in Hydrographics, else the sheet's."""
        p = self.project
        folder = p.hydro_results_dir if p.workflow == "hydrographics" else p.results_dir
        if folder is not None and (Path(folder) / "pattern.png").is_file():
            return Path(folder) / "pattern.png"
        return None

    def _show_pattern(self):
        self.pattern_panel.show_image(self.pattern_path())

    def load_bench(self, path: str | None = None) -> bool:
        """Plot error against run time from a `fabsim bench` bench.json (one series per case)."""
        if path is None:
            path, _ = QFileDialog.getOpenFileName(self, "Load bench.json", "", "bench.json (*.json)")
            if not path:
                return False
        try:
            series = load_bench_series(path)
        except FabsimError as exc:
            self.show_message("Cannot load the bench results", exc.one_line())
            return False
        self.bench_panel.show_series(series, str(path))
        self.docks["bench"].show()
        self.docks["bench"].raise_()
        self.log(f"bench results: {path} ({len(series)} cases)")
        return True

    def export_pdf(self, path: str | None = None) -> Path | None:
        src = self.pattern_path()
        if src is None:
            self.show_message("Export PDF", "Run a simulation first: there is no pattern to export.")
            return None
        if path is None:
            path, _ = QFileDialog.getSaveFileName(self, "Export pattern as PDF", "pattern.pdf", "PDF (*.pdf)")
            if not path:
                return None
        size = export_pdf(src, path)
        self.log(f"PDF written at {size[0]:.1f} × {size[1]:.1f} mm: {path}")
        return Path(path)

    def print_pattern(self):
        src = self.pattern_path()
        if src is None:
            self.show_message("Print", "Run a simulation first: there is no pattern to print.")
            return
        printed, small = print_dialog(self, src)
        if printed and small:
            self.show_message("Printed, but cropped", small)

    def print_preview(self):
        """The page as it will print (Qt's print preview; its paper choice warns when too small)."""
        src = self.pattern_path()
        if src is None:
            self.show_message("Print preview", "Run a simulation first: there is no pattern to print.")
            return None
        self.preview = dlg = preview_dialog(self, src)
        small = page_too_small(dlg.printer_, src)
        if small:
            self.log(f"print preview: {small}")
        return dlg

    # ------------------------------------------------------------------ projects
    def _confirm_discard(self) -> bool:
        """May the project be replaced (new, open, quit)? Unsaved changes ask: Save
        (True once saved; a cancelled save dialog keeps the project), Discard, Cancel."""
        if not self.project.dirty or os.environ.get("FABSIM_GUI_NO_CONFIRM"):
            return True
        r = QMessageBox.question(self, "Unsaved changes", "Save the changes of this project before closing it?",
                                 QMessageBox.Save | QMessageBox.Discard | QMessageBox.Cancel, QMessageBox.Save)
        if r == QMessageBox.Save:
            return self.save()
        return r == QMessageBox.Discard

    def new_project(self):
        if not self._busy("New project") and self._confirm_discard():
            self.project.new()
            self.undo_stack.clear()

    def open_dialog(self):
        if not self._confirm_discard():
            return
        f, _ = QFileDialog.getOpenFileName(self, "Open project", "", "fabsim projects (*.fabsim)")
        if f:
            self.open_project(f)

    def open_project(self, path) -> bool:
        if self._busy("Open project"):
            return False
        try:
            self.project.open(path)
        except (ProjectError, FabsimError, OSError, ValueError, KeyError) as exc:
            msg = exc.one_line() if isinstance(exc, FabsimError) else str(exc)
            self.show_message("Cannot open the project", msg)
            return False
        self.undo_stack.clear()
        self._add_recent(str(Path(path).resolve()))
        self.log(f"project opened: {path}")
        return True

    def save(self) -> bool:
        if self.project.path is None:
            return self.save_as_dialog()
        return self.save_as(self.project.path)

    def save_as_dialog(self) -> bool:
        f, _ = QFileDialog.getSaveFileName(self, "Save project", f"{self.project.name}.fabsim",
                                           "fabsim projects (*.fabsim)")
        return bool(f) and self.save_as(f)

    def save_as(self, path) -> bool:
        try:
            out = self.project.save(path)
        except FabsimError as exc:  # past the limits it could be opened again with; disk full; not a file
            self.show_message("Cannot save the project", exc.one_line())
            return False
        except OSError as exc:
            self.show_message("Cannot save the project", f"{path}: {exc}")
            return False
        self._add_recent(str(out.resolve()))
        self.log(f"project saved: {out}")
        return True

    def _add_recent(self, path: str):
        rec = [r for r in self.recent_files() if r != path]
        rec.insert(0, path)
        settings().setValue("recent", rec[:MAX_RECENT])
        self._refresh_recent()

    def recent_files(self) -> list[str]:
        v = settings().value("recent")
        return [v] if isinstance(v, str) else list(v or [])

    def _refresh_recent(self):
        self.recent_menu.clear()
        for r in self.recent_files():
            a = self.recent_menu.addAction(r)
            a.triggered.connect(lambda _=False, f=r: self._confirm_discard() and self._open_recent(f))

    def _open_recent(self, path: str) -> bool:
        """Open a recent project; one that is gone (moved, deleted) leaves the list with its message."""
        if not Path(path).exists():
            settings().setValue("recent", [r for r in self.recent_files() if r != path])
            self._refresh_recent()
            self.show_message("Cannot open the project", f"{path}: no longer there (removed from the recent files)")
            return False
        return self.open_project(path)

    # autosave and recovery
    def autosave_path(self) -> Path:
        return autosave_dir() / f"{self.session_id}.fabsim"

    def autosave_now(self) -> Path | None:
        if not self.project.dirty:
            return None
        path = self.autosave_path()
        try:
            self.project.save(path, as_autosave=True)
            path.with_suffix(".json").write_text(json.dumps({
                "pid": os.getpid(), "session": self.session_id, "name": self.project.name,
                "original": None if self.project.path is None else str(self.project.path),
                "time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}))
        except (OSError, FabsimError) as exc:
            self.log(f"autosave failed: {exc}")
            return None
        return path

    def remove_autosave(self):
        for f in (self.autosave_path(), self.autosave_path().with_suffix(".json")):
            f.unlink(missing_ok=True)

    def recover(self, autosave: Path) -> bool:
        """Open an autosave left by a crashed session; the project keeps its
        original file name (from the autosave's note) and stays unsaved."""
        info = {}
        try:
            info = json.loads(Path(autosave).with_suffix(".json").read_text())
        except (OSError, json.JSONDecodeError):
            pass
        if not self.open_project(autosave):
            return False
        p = self.project
        p.path = Path(info["original"]) if info.get("original") else None
        p.name = info.get("name") or "recovered"
        p.dirty = True
        p.changed.emit()
        for f in (Path(autosave), Path(autosave).with_suffix(".json")):
            f.unlink(missing_ok=True)
        self.log(f"recovered from {autosave}")
        return True

    def offer_recovery(self):
        cands = recovery_candidates()
        if not cands:
            return
        r = QMessageBox.question(self, "Recover", f"fabsim did not close cleanly. Recover the autosaved project "
                                 f"from {time.ctime(cands[-1].stat().st_mtime)}?")
        if r == QMessageBox.Yes:
            self.recover(cands[-1])
        else:
            for c in cands:
                c.unlink(missing_ok=True)
                c.with_suffix(".json").unlink(missing_ok=True)

    # ------------------------------------------------------------------ workflow
    def show_centre(self, which: str) -> None:
        """'viewport' (the 3D viewport) or 'drops' (the live Drops view, when open) in the centre."""
        live = self.drops_panel.live
        if which == "drops" and live is not None:
            if self.centre.indexOf(live) < 0:
                self.centre.addWidget(live)
            self.centre.setCurrentWidget(live)
        else:
            self.centre.setCurrentWidget(self.viewport)
        self.drops_panel.centre_button.setVisible(live is not None and self.centre.currentWidget() is not live)

    def _workflow_changed(self, name):
        i = {"thermoforming": 0, "hydrographics": 1, "drops": 2}[name]
        self.workflow_stack.setCurrentIndex(i)
        self.workflow_actions[name].setChecked(True)
        live = self.drops_panel.live
        if name != "drops" and live is not None and live.play_button.isChecked():
            live.set_playing(False)  # nobody watches it: it stops taking the CPU
        self.show_centre("drops" if name == "drops" else "viewport")
        self._show_pattern()

    # ------------------------------------------------------------------ close
    def closeEvent(self, ev):
        if not self._confirm_discard():
            ev.ignore()
            return
        if self.is_running():
            self.worker.cancel()
            self.worker.wait(5000)
        s = settings()
        s.setValue("geometry", self.saveGeometry())
        s.setValue("state", self.saveState())
        s.sync()
        self.remove_autosave()
        self.device_panel.shutdown()
        self.viewport.finalize()
        self.drops_panel.shutdown()
        _LIVE_SESSIONS.discard(self.session_id)
        self.autosave_timer.stop()
        shutil.rmtree(self.run_root, ignore_errors=True)
        self.project.cleanup()
        ev.accept()

    # ------------------------------------------------------------------ drag and drop
    def dragEnterEvent(self, ev):
        if ev.mimeData().hasUrls():
            ev.acceptProposedAction()

    def dropEvent(self, ev):
        """A dropped .fabsim opens; a dropped mesh is imported with the current placement."""
        for url in ev.mimeData().urls():
            f = url.toLocalFile()
            if f.endswith(".fabsim"):
                if self._confirm_discard():
                    self.open_project(f)
                return
            if Path(f).suffix.lower() in MESH_SUFFIXES:
                self.import_model(f, None, self.import_panel.placement())
                return
