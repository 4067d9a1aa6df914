"""The Drops workflow's live view: the drop scenes played in the application with the mouse
wiper (thesis §2.5, Fig 2.17), the engine's `DropsView` (sim/droplets/view.py) embedded in a
QVTKRenderWindowInteractor as app/gui/viewport.py does.

The UI thread never waits on the simulation: a worker thread builds the scene
(`DropsView.prepare`) and steps it (`DropsView.step` gives a copied `Snapshot`); a 30 ms
UI timer installs a prepared scene (fast: actors only) and draws the newest snapshot. A
5 ms heartbeat timer measures the UI thread's largest gap between two ticks
(`ui_stats()["max_gap_s"]`, measured anew from each installed scene on: while it plays),
the number the rule "the UI never blocks on a simulation for more than ~50 ms" is about,
and that gap less the drawing inside it (`max_gap_not_drawing_s`: what the simulation
cost the UI thread; the software-GL render of tens of thousands of triangles is the rest);
the largest gap while a scene was being built is kept apart (`max_gap_build_s`: the first
build imports trimesh/scipy/manifold3d, whose module initialisation holds the GIL). Left-drag on the glass moves the wiper (rain-on-glass),
Ctrl/Shift-drag turns the camera. Under QT_QPA_PLATFORM=offscreen (no OpenGL in Qt, see
STACK.md) the view draws into a renderer with no window: it steps and counts, shows nothing.
"""
from __future__ import annotations

import threading
import time

from PySide6.QtCore import QTimer, Signal
from PySide6.QtWidgets import QComboBox, QHBoxLayout, QLabel, QPushButton, QVBoxLayout, QWidget

from fabsim.app.gui.viewport import vtk_can_render
from fabsim.sim.droplets.inputs import DropletInputs
from fabsim.sim.droplets.view import vtk_modules, DropsView

LIVE_SCENES = ("rain-on-glass", "sessile", "two-drops", "lotus-leaf", "hydrophilic-impact", "faucet",
               "shrinking-sphere")
LIVE_RAIN_DROPS = 400
DRAW_INTERVAL_MS = 30
HEARTBEAT_MS = 5


class DropsLive(QWidget):
    """Play / pause / reset, a scene choice, the live 3D view and its numbers."""

    stats_changed = Signal(dict)
    failed = Signal(str)

    def __init__(self, parent=None, scene: str = "rain-on-glass", inputs_factory=None):
        super().__init__(parent)

        # live rain keeps falling for a while (the scene's default stops spawning at 40 drops)
        self._inputs_factory = inputs_factory or (
            lambda name: DropletInputs(scene=name, drops=LIVE_RAIN_DROPS if name == "rain-on-glass" else None))
        lay = QVBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        bar = QHBoxLayout()
        self.scene = QComboBox()
        self.scene.addItems(list(LIVE_SCENES))
        self.scene.setCurrentText(scene)
        self.scene.currentTextChanged.connect(lambda _: self.reset())
        self.play_button = QPushButton("Play")
        self.play_button.setCheckable(True)
        self.play_button.toggled.connect(self.set_playing)
        self.reset_button = QPushButton("Reset")
        self.reset_button.clicked.connect(self.reset)
        for w in (self.scene, self.play_button, self.reset_button):
            bar.addWidget(w)
        lay.addLayout(bar)
        rc = vtk_modules()
        self.vtk_widget = None
        if vtk_can_render():
            from vtkmodules.qt.QVTKRenderWindowInteractor import QVTKRenderWindowInteractor

            self.vtk_widget = QVTKRenderWindowInteractor(self)
            self.vtk_widget.setMinimumSize(320, 260)
            lay.addWidget(self.vtk_widget, 1)
            self.render_window = self.vtk_widget.GetRenderWindow()
            self.render_window.SetMultiSamples(0)   # software GL: multisampling cost ~0.1 s a frame
            self.ren = rc.vtkRenderer()
            self.render_window.AddRenderer(self.ren)
            iren = self.render_window.GetInteractor()
            from vtkmodules.vtkInteractionStyle import vtkInteractorStyleTrackballCamera

            iren.SetInteractorStyle(vtkInteractorStyleTrackballCamera())
        else:
            self.render_window = None
            self.ren = rc.vtkRenderer()     # no window: the view steps and counts, draws nowhere
            iren = None
            note = QLabel("3D view: not available on this display platform\n(VTK renders in Qt under a "
                          "real display or Xvfb); the simulation still runs.")
            note.setWordWrap(True)
            lay.addWidget(note, 1)
        self.status = QLabel("Press Play to start the scene.")
        self.status.setWordWrap(True)
        lay.addWidget(self.status)
        self.view = DropsView(self._inputs_factory(scene), self.ren, iren, build=False)
        if self.vtk_widget is not None:
            self.vtk_widget.Initialize()
        # worker state (the worker thread owns the simulation between installs)
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._installed = threading.Event()
        self._quit = False
        self._playing = False
        self._want_inputs = None         # a scene to prepare
        self._pending = None             # a prepared scene for the UI to install
        self._latest = None              # newest snapshot
        self._drawn = None
        self._next_draw = 0.0
        self.error = None
        self.step_thread_ids: set[int] = set()
        self._thread = threading.Thread(target=self._work, name="drops-live", daemon=True)
        self._thread.start()
        self._draw_timer = QTimer(self)
        self._draw_timer.timeout.connect(self._on_draw)
        self._draw_timer.start(DRAW_INTERVAL_MS)
        self._beat = QTimer(self)
        self._beat.timeout.connect(self._on_beat)
        self._last_beat = None
        self.max_gap_s = 0.0
        self.max_gap_build_s = 0.0
        self.max_gap_not_drawing_s = 0.0
        self.max_render_s = 0.0
        self._drawing_s = 0.0
        self.beats = 0
        self._beat.start(HEARTBEAT_MS)
        self._built = False

    # ------------------------------------------------------------ controls
    def set_playing(self, on: bool) -> None:
        if on and not self._built and self._want_inputs is None and self._pending is None:
            self.reset()
        self._playing = bool(on)
        if self.play_button.isChecked() != bool(on):
            self.play_button.blockSignals(True)
            self.play_button.setChecked(bool(on))
            self.play_button.blockSignals(False)
        self.play_button.setText("Pause" if on else "Play")
        self._wake.set()

    def reset(self) -> None:
        """Rebuild the chosen scene (in the worker); it plays on if it was playing."""
        with self._lock:
            self._want_inputs = self._inputs_factory(self.scene.currentText())
        self.status.setText(f"{self.scene.currentText()}: building…")
        self._wake.set()

    def steps(self) -> int:
        return self.view.sim.steps if self.view.sim is not None else 0

    def ui_stats(self) -> dict:
        return dict(max_gap_s=self.max_gap_s, max_gap_not_drawing_s=self.max_gap_not_drawing_s,
                    max_render_s=self.max_render_s, max_gap_build_s=self.max_gap_build_s, heartbeats=self.beats,
                    heartbeat_interval_s=HEARTBEAT_MS / 1e3)

    def reset_gap(self) -> None:
        self.max_gap_s, self.beats, self._last_beat = 0.0, 0, None
        self.max_gap_not_drawing_s = self.max_render_s = self._drawing_s = 0.0

    def shutdown(self) -> None:
        """Stop the worker (the window closes); idempotent."""
        self._quit = True
        self._wake.set()
        self._installed.set()
        if self._thread.is_alive():
            self._thread.join(10.0)
        if not self._thread.is_alive():   # let go of the simulation (core objects) now, not at exit
            # all of it: the scene too (view.scene.solids is the DropSolids), see DropsView.release
            self._latest = self._pending = self._drawn = None
            self.view.release()
        self._draw_timer.stop()
        self._beat.stop()
        if self.vtk_widget is not None:
            self.vtk_widget.Finalize()
            self.vtk_widget = None

    # ------------------------------------------------------------ worker thread
    def _work(self) -> None:
        while not self._quit:
            with self._lock:
                want, self._want_inputs = self._want_inputs, None
            try:
                if want is not None:
                    prep = self.view.prepare(want)
                    self._installed.clear()
                    self._pending = prep
                    self._installed.wait()        # the UI swaps it in; no step meanwhile
                    continue
                if self._playing and self._built and self._pending is None:
                    self._latest = self.view.step()
                    self.step_thread_ids.add(threading.get_ident())
                    time.sleep(0)                 # let the UI thread have the GIL between steps
                    continue
            except Exception as exc:  # noqa: BLE001 - shown to the user, the worker stays alive
                self.error = f"{type(exc).__name__}: {exc}"
                self._playing = False
                self._pending = None
            self._wake.wait(0.05)
            self._wake.clear()

    # ------------------------------------------------------------ UI thread
    def _on_beat(self) -> None:
        now = time.perf_counter()
        if self._last_beat is not None:
            gap = now - self._last_beat
            self.max_gap_s = max(self.max_gap_s, gap)
            # the part of the gap not spent drawing: what the simulation (GIL) cost the UI
            self.max_gap_not_drawing_s = max(self.max_gap_not_drawing_s, gap - self._drawing_s)
        self._last_beat = now
        self._drawing_s = 0.0
        self.beats += 1

    def _render(self) -> None:
        if self.render_window is not None and self.isVisible():
            t = time.perf_counter()
            self.render_window.Render()
            dt = time.perf_counter() - t
            self.max_render_s = max(self.max_render_s, dt)
            self._drawing_s += dt

    def _on_draw(self) -> None:
        if self.error is not None:
            msg, self.error = self.error, None
            self.set_playing(False)
            self.status.setText(f"stopped: {msg}")
            self.failed.emit(msg)
            return
        prep = self._pending
        if prep is not None:
            self.view.install(prep)
            self.max_gap_build_s = max(self.max_gap_build_s, self.max_gap_s)
            self.reset_gap()                      # from here on: the gaps while it plays
            self._pending = None
            self._built = True
            self._latest = self._drawn = None
            self._installed.set()
            self._render()
            self.status.setText(f"{self.view.inputs.scene}: ready — "
                                + ("left-drag on the glass moves the wiper; " if self.view.wiper is not None else "")
                                + "ctrl/shift-drag turns the camera")
            return
        snap = self._latest
        if snap is None or snap is self._drawn or time.perf_counter() < self._next_draw:
            return
        t = time.perf_counter()
        self.view.draw(snap)
        self._drawing_s += time.perf_counter() - t
        self._drawn = snap
        self._render()
        # a slow (software GL) frame: leave the UI thread idle twice as long before the next
        self._next_draw = time.perf_counter() + 2.0 * (time.perf_counter() - t)
        st = snap.stats
        self.status.setText(f"{self.view.inputs.scene}: t = {snap.t:.3f} s, step {snap.steps}, {snap.drops} drops, "
                            f"{len(snap.F)} triangles, {st.get('steps_per_s_recent', 0.0):.1f} steps/s, "
                            f"UI gap ≤ {1e3 * self.max_gap_s:.0f} ms")
        self.stats_changed.emit(dict(st, t=snap.t, drops=snap.drops, triangles=len(snap.F)))

    def closeEvent(self, ev):
        self.shutdown()
        super().closeEvent(ev)
