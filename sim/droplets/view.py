"""`fabsim droplets SCENE --view`: the drop scenes played live in a VTK window (thesis §2.5,
Fig 2.17: "the user moves a wiper over the glass with the mouse; it pushes the drops on
its path aside").

`DropsView` is the view: it takes a vtkRenderer (and the vtkRenderWindowInteractor whose
mouse it listens to), builds the scene's DropSim (`droplets.build_drop_sim`), and draws the
drops, the solids and a text line of frame time, steps per second and drop count. On
`rain-on-glass` it adds the wiper (sim/droplets/wiper.py): a left-button drag moves it over
the glass (the pointer is picked on the plate's plane; each pick is stamped with the
simulation time it arrives at); Ctrl or Shift + left drag, middle and right buttons work
the camera. The application embeds the same class in Qt (app/gui/drops_live.py), which steps
off its UI thread: so the stepping (`step()`, returns a `Snapshot`) and the drawing
(`draw(snapshot)`) are separate, and `advance()` does both for a plain window.

`run_view(inputs, frames=None)` opens its own window and plays until it is closed or
`frames` frames were shown (then it exits by itself: testable). Engine side only: VTK,
no Qt. Units: mm, s.
"""
from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field

import numpy as np

from fabsim.sim.droplets.inputs import DropletInputs
from fabsim.sim.droplets.simulation import build_drop_sim
from fabsim.sim.errors import InputError, SolverError
from fabsim import _core
from fabsim.sim.droplets.wiper import rain_wiper
from fabsim.sim.outputs import atomic_output_dir
from fabsim.sim.report import plain, Report

DROP_COLOUR = (0.25, 0.55, 0.95)
SOLID_COLOUR = (0.75, 0.78, 0.8)
WIPER_COLOUR = (0.95, 0.45, 0.1)
BACKGROUND = (0.12, 0.13, 0.15)


@dataclass
class Snapshot:
    """What one frame draws, copied out of the simulation (safe to hand to another thread)."""
    V: np.ndarray                  # (n,3) drop vertices [mm]
    F: np.ndarray                  # (m,3)
    N: np.ndarray                  # (n,3) unit vertex normals
    t: float                       # simulated time [s]
    steps: int
    drops: int
    wiper: tuple | None = None     # (center, axes, size) of the wiper box
    step_s: float = 0.0            # wall time of this frame's steps [s]
    stats: dict = field(default_factory=dict)


def vtk_modules():
    import vtkmodules.vtkInteractionStyle  # noqa: F401
    import vtkmodules.vtkRenderingFreeType  # noqa: F401
    import vtkmodules.vtkRenderingOpenGL2  # noqa: F401
    import vtkmodules.vtkRenderingCore as rc

    return rc


def _polydata(V, F, N=None):
    import vtkmodules.vtkCommonCore as cc
    import vtkmodules.vtkCommonDataModel as dm
    from vtkmodules.util import numpy_support as ns

    pts = cc.vtkPoints()
    pts.SetData(ns.numpy_to_vtk(np.ascontiguousarray(V, dtype=np.float64), deep=True))
    f = np.ascontiguousarray(np.asarray(F, dtype=np.int64).reshape(-1))
    cells = dm.vtkCellArray()
    cells.SetData(ns.numpy_to_vtkIdTypeArray(np.arange(0, len(f) + 1, 3, dtype=np.int64), deep=True),
                  ns.numpy_to_vtkIdTypeArray(f, deep=True))
    poly = dm.vtkPolyData()
    poly.SetPoints(pts)
    poly.SetPolys(cells)
    if N is not None and len(N) == len(V):
        poly.GetPointData().SetNormals(ns.numpy_to_vtk(np.ascontiguousarray(N, dtype=np.float64), deep=True))
    return poly


def _view_box(sim):
    """A box around the drops, and the solids' neighbourhood (the scenes' plates and
    models are around the origin)."""
    V = sim.mesh.V
    lo, hi = (V.min(0), V.max(0)) if len(V) else (-np.ones(3), np.ones(3))
    pad = max(2.0, 0.75 * float((hi - lo).max()))
    lo, hi = lo - pad, hi + pad
    if sim.solids is not None:
        lo, hi = np.minimum(lo, -7.0), np.maximum(hi, 7.0)
    return lo, hi


def _solids_surface(sim):
    """vtkPolyData of the static solids for drawing: planes as squares over the view box,
    boxes, and mesh solids as their triangles. None without solids."""
    s = sim.solids
    if s is None or s.n_solids == 0:
        return None
    import trimesh

    lo, hi = _view_box(sim)
    c0, half = 0.5 * (lo + hi), 0.5 * float((hi - lo).max())
    Vs, Fs, off = [], [], 0

    def add(V, F):
        nonlocal off
        Vs.append(np.asarray(V, float))
        Fs.append(np.asarray(F, np.int64) + off)
        off += len(V)

    for k in range(s.n_planes):
        p, n = (np.asarray(a, float) for a in s.plane(k))
        c = c0 - ((c0 - p) @ n) * n
        u = np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0])
        u /= np.linalg.norm(u)
        v = np.cross(n, u)
        add([c + half * (su * u + sv * v) for su, sv in ((-1, -1), (1, -1), (1, 1), (-1, 1))], [[0, 1, 2], [0, 2, 3]])
    for k in range(s.n_boxes):
        blo, bhi = (np.asarray(a, float) for a in s.box(k))
        b = trimesh.creation.box(extents=bhi - blo)
        add(np.asarray(b.vertices) + 0.5 * (blo + bhi), b.faces)
    for k in range(s.n_meshes):
        add(*s.mesh(k))
    return _polydata(np.concatenate(Vs), np.concatenate(Fs))


class DropsView:
    """A drop scene played in a VTK renderer.

    inputs: the scene's DropletInputs (frames is ignored: the view plays until stopped).
    renderer: vtkRenderer to draw into; interactor: its vtkRenderWindowInteractor (None: no
        mouse, e.g. offscreen). steps_per_frame: simulation steps per drawn frame.
    wiper: add the mouse wiper (default: on rain-on-glass).
    build: build the scene now; False: nothing is shown until `install(prepare(inputs))`
        (an embedding application prepares off its UI thread).
    """

    def __init__(self, inputs: DropletInputs, renderer, interactor=None, *, steps_per_frame: int = 1,
                 wiper: bool | None = None, build: bool = True):
        self.rc = vtk_modules()
        self.inputs = inputs
        self.ren = renderer
        self.iren = interactor
        self.steps_per_frame = max(1, int(steps_per_frame))
        self.want_wiper = (inputs.scene == "rain-on-glass") if wiper is None else bool(wiper)
        self.ren.SetBackground(*BACKGROUND)
        self._actors: list = []
        self._dragging = False
        self.drags = 0                 # mouse picks that reached the wiper
        self._observers: list = []
        self.sim = self.wiper = self.plate = self.scene = self.setup = None
        if build:
            self.reset()
        if interactor is not None:
            self._attach_mouse(interactor)

    # ------------------------------------------------------------ scene
    def reset(self, inputs: DropletInputs | None = None) -> None:
        """(Re)build the simulation and its actors (scene change or the reset button)."""
        self.install(self.prepare(inputs or self.inputs))

    def prepare(self, inputs: DropletInputs) -> dict:
        """The heavy part of a reset, touching no actor (may run off the UI thread): the
        scene's DropSim, its wiper, and the static solids' surface."""
        want_wiper = inputs.scene == "rain-on-glass" if inputs is not self.inputs else self.want_wiper
        sim, scene, setup = build_drop_sim(inputs)
        solids_surface = _solids_surface(sim)     # before the wiper: the static solids only
        wiper = None
        if want_wiper and sim.solids is not None:
            wiper = rain_wiper(sim, float(scene.notes.get("tilt_deg", 0.0)))
        return dict(inputs=inputs, sim=sim, scene=scene, setup=setup, wiper=wiper, solids_surface=solids_surface,
                    want_wiper=want_wiper)

    def install(self, prep: dict) -> None:
        """Swap the prepared scene in and rebuild the actors (UI thread; fast)."""
        for a in self._actors:
            self.ren.RemoveViewProp(a)
        self._actors = []
        self.inputs, self.want_wiper = prep["inputs"], prep["want_wiper"]
        self.sim, self.scene, self.setup, self.wiper = prep["sim"], prep["scene"], prep["setup"], prep["wiper"]
        self.plate = (np.zeros(3), self.wiper.n) if self.wiper is not None else None
        if prep["solids_surface"] is not None:
            m = self.rc.vtkPolyDataMapper()
            m.SetInputData(prep["solids_surface"])
            m.ScalarVisibilityOff()
            a = self.rc.vtkActor()
            a.SetMapper(m)
            a.GetProperty().SetColor(*SOLID_COLOUR)
            # opaque: translucency makes VTK sort or peel every frame (3x slower in software GL)
            a.PickableOff()
            self._add(a)
        self.frame_times: list[float] = []    # wall time per shown frame (steps + draw) [s]
        self.step_times: list[float] = []     # wall time of the steps per frame [s]
        self.volume_drift_max = 0.0           # |V - V_rest| / V_rest of all drops, largest after a frame
        self._last_frame_end = None
        self.drops_actor = self.rc.vtkActor()
        m = self.rc.vtkPolyDataMapper()
        self.drops_actor.SetMapper(m)
        p = self.drops_actor.GetProperty()
        p.SetColor(*DROP_COLOUR)
        p.SetSpecular(0.6)
        p.SetSpecularPower(40)
        self._add(self.drops_actor)
        if self.wiper is not None:
            import vtkmodules.vtkFiltersSources as fs

            cube = fs.vtkCubeSource()
            cube.SetXLength(1.0)
            cube.SetYLength(1.0)
            cube.SetZLength(1.0)
            wm = self.rc.vtkPolyDataMapper()
            wm.SetInputConnection(cube.GetOutputPort())
            self.wiper_actor = self.rc.vtkActor()
            self.wiper_actor.SetMapper(wm)
            self.wiper_actor.GetProperty().SetColor(*WIPER_COLOUR)
            self.wiper_actor.PickableOff()
            self._add(self.wiper_actor)
        self.text = self.rc.vtkTextActor()
        self.text.GetTextProperty().SetFontSize(16)
        self.text.GetTextProperty().SetColor(0.9, 0.9, 0.9)
        self.text.SetDisplayPosition(10, 10)
        self.ren.AddViewProp(self.text)
        self._actors.append(self.text)
        self.draw(self.snapshot(0.0))
        self._place_camera()

    def _add(self, actor):
        self.ren.AddActor(actor)
        self._actors.append(actor)

    def _view_box(self):
        return _view_box(self.sim)

    def _place_camera(self):
        lo, hi = self._view_box()
        c = 0.5 * (lo + hi)
        cam = self.ren.GetActiveCamera()
        if self.plate is not None:   # look at the glass from the front, slightly from above
            n = self.plate[1]
            cam.SetFocalPoint(*c)
            cam.SetPosition(*(c + 40.0 * (n + np.array([0.0, -0.25, 0.2]))))
            cam.SetViewUp(0.0, 0.0, 1.0)
        else:
            cam.SetFocalPoint(*c)
            cam.SetPosition(*(c + 40.0 * np.array([0.0, -0.8, 0.6])))
            cam.SetViewUp(0.0, 0.0, 1.0)
        self.ren.ResetCamera(*np.c_[lo, hi].ravel())
        cam.Dolly(1.5)   # the reset fits the box's bounding sphere: closer in on the plate
        self.ren.ResetCameraClippingRange()

    # ------------------------------------------------------------ stepping and drawing
    def snapshot(self, step_s: float) -> Snapshot:
        m = self.sim.mesh
        V = np.asarray(m.V)
        N = np.asarray(m.vertex_normals()) if m.n_faces else np.zeros((0, 3))
        return Snapshot(V=V, F=np.asarray(m.F), N=N, t=self.sim.t, steps=self.sim.steps, drops=m.n_drops,
                        wiper=self.wiper.box() if self.wiper is not None else None, step_s=step_s,
                        stats=self.stats())

    def step(self) -> Snapshot:
        """Run `steps_per_frame` simulation steps; the frame to draw. (May run off the UI thread.)"""
        t0 = time.perf_counter()
        for _ in range(self.steps_per_frame):
            self.sim.step()
            if not np.isfinite(self.sim.mesh.V).all():
                raise SolverError(f"droplets view: non-finite vertex position at step {self.sim.steps}")
        dt = time.perf_counter() - t0
        self.step_times.append(dt)
        m = self.sim.mesh
        rest = float(sum(m.rest_volume))
        if rest > 0 and self.sim.volume_mode != "none":
            self.volume_drift_max = max(self.volume_drift_max, abs(float(sum(m.volumes())) / rest - 1.0))
        return self.snapshot(dt)

    def draw(self, snap: Snapshot) -> None:
        """Update the actors from a snapshot (the caller renders)."""
        self.drops_actor.GetMapper().SetInputData(_polydata(snap.V, snap.F, snap.N))
        if snap.wiper is not None and self.wiper is not None:
            import vtkmodules.vtkCommonMath as cm

            c, R, size = snap.wiper
            M = np.eye(4)
            M[:3, :3] = R * size[None, :]
            M[:3, 3] = c
            mat = cm.vtkMatrix4x4()
            mat.DeepCopy(M.ravel().tolist())
            self.wiper_actor.SetUserMatrix(mat)
        now = time.perf_counter()
        if self._last_frame_end is not None:
            self.frame_times.append(now - self._last_frame_end)
        self._last_frame_end = now
        st = snap.stats
        self.text.SetInput(f"{self.inputs.scene}   t = {snap.t:.3f} s   step {snap.steps}   drops {snap.drops}   "
                           f"triangles {len(snap.F)}\nframe {1e3 * st.get('frame_s_recent', 0.0):.1f} ms   "
                           f"{st.get('steps_per_s_recent', 0.0):.1f} steps/s"
                           + ("   (left-drag: wiper; ctrl/shift-drag: camera)" if self.wiper is not None else ""))

    def advance(self) -> Snapshot:
        """Step, draw and render one frame (a plain window's timer)."""
        snap = self.step()
        self.draw(snap)
        self.ren.GetRenderWindow().Render()
        return snap

    def stats(self) -> dict:
        st = np.asarray(self.step_times[-30:])
        ft = np.asarray(self.frame_times[-30:])
        return dict(frames=len(self.step_times), steps=self.sim.steps,
                    steps_per_s_recent=float(self.steps_per_frame * len(st) / st.sum()) if st.sum() > 0 else 0.0,
                    frame_s_recent=float(ft.mean()) if len(ft) else 0.0)

    def report(self) -> dict:
        """Measurements of the live run for report.json."""
        st = np.asarray(self.step_times) if self.step_times else np.zeros(1)
        ft = np.asarray(self.frame_times) if self.frame_times else np.zeros(1)
        m = self.sim.mesh
        out = dict(frames=len(self.step_times), steps=self.sim.steps, simulated_time_s=self.sim.t,
                   steps_per_s_simulation=float(self.steps_per_frame * len(st) / max(st.sum(), 1e-12)),
                   frames_per_s_with_rendering=float(1.0 / ft.mean()) if ft.mean() > 0 else None,
                   steps_per_s_with_rendering=float(self.steps_per_frame / ft.mean()) if ft.mean() > 0 else None,
                   mean_frame_s=float(ft.mean()), worst_frame_s=float(ft.max()),
                   drops=m.n_drops, triangles=m.n_faces, mouse_picks=self.drags,
                   mesh_health_worst=dict(self.sim.health_worst), mesh_bad_steps=self.sim.health_bad_steps,
                   topology=dict(self.sim.topology),
                   op_time_s={k: float(v) for k, v in self.sim.timings.items()},
                   volume_relative_drift_max=self.volume_drift_max)
        if self.wiper is not None:
            out["wiper"] = self.wiper.stats()
        return out

    # ------------------------------------------------------------ mouse
    def _attach_mouse(self, iren):
        style = iren.GetInteractorStyle()
        if style is None or not style.IsA("vtkInteractorStyleTrackballCamera"):
            from vtkmodules.vtkInteractionStyle import vtkInteractorStyleTrackballCamera

            style = vtkInteractorStyleTrackballCamera()
            iren.SetInteractorStyle(style)
        self.style = style
        # observers on the style replace its own handling; we forward when not wiping
        self._observers = [style.AddObserver("LeftButtonPressEvent", self._on_press),
                           style.AddObserver("MouseMoveEvent", self._on_move),
                           style.AddObserver("LeftButtonReleaseEvent", self._on_release)]

    def detach(self):
        for o in self._observers:
            self.style.RemoveObserver(o)
        self._observers = []

    def release(self) -> None:
        """Let go of the simulation and the mouse (the window closes; `reset` or `install`
        builds again). Drops every reference this view holds to the core's objects: the
        DropSim (its DropMesh; its hooks, the wiper among them), the wiper and the scene,
        whose `solids` is the DropSolids the wiper's blade lives in. An embedding widget can
        outlive the core module's teardown (Qt signal connections hold the main window's
        bound methods, out of the garbage collector's sight; nanobind then reports whatever
        core object is still held as leaked), so it is let go of here, not left to the view's
        own end. The style's observers are bound methods of
        this view: removing them also breaks the view -> style -> observer -> view cycle,
        so the view is freed by reference counting, not only by a later garbage collection."""
        self.detach()
        for a in self._actors:
            self.ren.RemoveViewProp(a)
        self._actors = []
        self._dragging = False
        self.sim = self.wiper = self.plate = self.scene = self.setup = None

    def pick_plate(self, x: float, y: float) -> np.ndarray | None:
        """The point of the plate's plane under display pixel (x, y), None if the ray misses it."""
        if self.plate is None:
            return None
        r = self.ren
        ends = []
        for z in (0.0, 1.0):
            r.SetDisplayPoint(float(x), float(y), z)
            r.DisplayToWorld()
            w = np.array(r.GetWorldPoint(), float)
            ends.append(w[:3] / w[3])
        p0, p1 = ends
        q, n = self.plate
        dn = (p1 - p0) @ n
        if abs(dn) < 1e-12:
            return None
        s = ((q - p0) @ n) / dn
        return p0 + s * (p1 - p0) if s >= 0 else None

    def world_to_display(self, p) -> tuple[float, float]:
        r = self.ren
        r.SetWorldPoint(float(p[0]), float(p[1]), float(p[2]), 1.0)
        r.WorldToDisplay()
        x, y, _ = r.GetDisplayPoint()
        return x, y

    def _wiping(self):
        i = self.iren
        return self.wiper is not None and self.sim is not None and not (i.GetControlKey() or i.GetShiftKey())

    def _target(self):
        x, y = self.iren.GetEventPosition()
        p = self.pick_plate(x, y)
        if p is not None:
            self.wiper.set_target(p, self.sim.t)
            self.drags += 1

    def _on_press(self, obj, ev):
        if self._wiping():
            self._dragging = True
            self._target()
        else:
            self.style.OnLeftButtonDown()

    def _on_move(self, obj, ev):
        if self._dragging:
            self._target()
        else:
            self.style.OnMouseMove()

    def _on_release(self, obj, ev):
        if self._dragging:
            self._dragging = False
            self._target()
        else:
            self.style.OnLeftButtonUp()


def run_view(inputs: DropletInputs, frames: int | None = None, out_dir=None, size=(1100, 760),
             steps_per_frame: int = 1, script=None) -> dict:
    """Open a window playing the scene; returns the live run's measurements (also written to
    out_dir/report.json when out_dir is given). frames: stop after that many frames (None:
    until the window is closed). script: optional callable(view, frame) run before each
    frame (scripted mouse input in tests and demos)."""
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise InputError(None, "--view needs a display (DISPLAY is not set): run it on a desktop, "
                               "or under Xvfb (xvfb-run fabsim droplets ... --view --frames N)")
    if frames is not None and frames < 1:
        raise InputError(None, "--frames must be >= 1")
    from vtkmodules.vtkInteractionStyle import vtkInteractorStyleTrackballCamera

    if inputs.threads:
        _core.set_num_threads(int(inputs.threads))
    rc = vtk_modules()
    report = Report("droplets-view", dict(inputs=__import__("dataclasses").asdict(inputs), frames_limit=frames))
    win = rc.vtkRenderWindow()
    win.SetMultiSamples(0)   # 8x multisampling made each software-GL frame ~0.1 s slower
    win.SetSize(*size)
    win.SetWindowName(f"fabsim droplets {inputs.scene}")
    ren = rc.vtkRenderer()
    win.AddRenderer(ren)
    iren = rc.vtkRenderWindowInteractor()
    iren.SetRenderWindow(win)
    iren.SetInteractorStyle(vtkInteractorStyleTrackballCamera())
    with report.stage("setup"):
        view = DropsView(inputs, ren, iren, steps_per_frame=steps_per_frame)
    iren.Initialize()
    win.Render()
    state = dict(frame=0, error=None)

    def on_timer(obj, ev):
        if state["frame"] >= (frames if frames is not None else math.inf):
            iren.TerminateApp()
            return
        try:
            if script is not None:
                script(view, state["frame"])
            view.advance()
        except Exception as exc:   # leave the event loop; re-raised below
            state["error"] = exc
            iren.TerminateApp()
            return
        state["frame"] += 1

    iren.AddObserver("TimerEvent", on_timer)
    iren.CreateRepeatingTimer(1)
    with report.stage("play"):
        iren.Start()
    live = view.report()
    bounded = view.wiper.bounded() if view.wiper is not None else None
    view.release()     # the simulation's core objects go now (and the view's observer cycle with them)
    iren.RemoveObservers("TimerEvent")   # on_timer holds the view
    win.Finalize()
    iren.TerminateApp()
    if state["error"] is not None:
        raise state["error"]
    report.set("live", live)
    report.set("bounded", bounded if bounded is not None else {})
    report.operator("wiper", bounded is not None,
                    "mouse-driven blade on the glass (§2.5): eq 2.1 with its velocity, its push carried through "
                    "the drops it touches (not in the thesis), per-step motion bounded against tunnelling"
                    if bounded is not None else "only on rain-on-glass")
    report.finish(ok=True)
    if out_dir is not None:
        from pathlib import Path

        with atomic_output_dir(Path(out_dir)) as tmp:
            report.data = plain(report.data)
            (tmp / "report.json").write_text(report.to_json())
    return report.data
