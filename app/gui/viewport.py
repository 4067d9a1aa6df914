"""The central 3D viewport (VTK in Qt): the placed mold with its texture, the
bed and work-area frame, the formed sheet with a colour map, vents as spheres
and dipping directions as arrows.

`make_viewport()` gives a `Viewport` (QVTKRenderWindowInteractor) where VTK can
render in a Qt window (a real display or Xvfb) and a `NullViewport` (same
methods, a plain label) under QT_QPA_PLATFORM=offscreen, where VTK in Qt cannot
render (see STACK.md). The viewport only draws and picks; it emits what the
user did (`surface_clicked`, `vent_drag_*`) and the window turns that into
undoable project edits.
"""
from __future__ import annotations

import numpy as np
from PySide6.QtCore import QObject, Qt, Signal
from PySide6.QtGui import QGuiApplication
from PySide6.QtWidgets import QLabel, QVBoxLayout, QWidget
from fabsim.sim.preview import polydata, texture_of, vertex_normals
from fabsim.sim.thermoforming.map_images import undercut_colours

FIELDS = {"area_stretch": "area stretch A/A0", "thickness_mm": "thickness (mm)", "attached": "attached",
          "air_pocket": "air pocket (first pass)", "trapped_air": "trapped air at the end",
          "height_mm": "height (mm)", "web": "web height above the bed (mm)"}
BACKGROUND_DARK = (0.16, 0.17, 0.19)
BACKGROUND_LIGHT = (0.86, 0.87, 0.89)
VENT_COLOUR = (1.0, 0.25, 0.1)
VENT_SELECTED = (1.0, 0.9, 0.1)
# multi-immersion region colours (sim/multi_immersion's palette), cycled beyond eight dips
REGION_COLOURS = np.array([[0.90, 0.30, 0.25], [0.25, 0.55, 0.90], [0.30, 0.75, 0.35], [0.95, 0.70, 0.15],
                           [0.60, 0.40, 0.80], [0.20, 0.75, 0.75], [0.85, 0.45, 0.65], [0.55, 0.55, 0.30]])


def colour_range(vals) -> tuple[float, float]:
    """The colour map's range for a field: its min and max, widened to at least 1 %
    of its magnitude (at least 1) so a nearly constant field (the flat sheet's area
    stretch 1 ± 1e-6 before it touches the mold) shows as one colour, not as its
    rounding noise spread over the whole scale."""
    v = np.asarray(vals, float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return 0.0, 1.0
    lo, hi = float(v.min()), float(v.max())
    span = 0.01 * max(1.0, abs(lo), abs(hi))
    if hi - lo < span:
        hi = lo + span
    return lo, hi


def arrow_clearance(vertices, centre, d) -> float:
    """How far from `centre` against the dipping direction d (unit) a direction arrow's
    tip sits so that it stays outside the model: the vertices' largest extent along -d
    from the centre, plus 5 % of the model's size (mm)."""
    v = np.asarray(vertices, float) - np.asarray(centre, float)
    size = float(np.ptp(np.asarray(vertices, float), axis=0).max())
    return float(max(0.0, (v @ -np.asarray(d, float)).max())) + 0.05 * size


def vtk_can_render() -> bool:
    return QGuiApplication.platformName() not in ("offscreen", "minimal")


def _sharp_edged(poly):
    """Normals split at edges sharper than 40° (a machined mold's rims and walls): averaged
    across them, the shading smeared the block's edges into streaks."""
    from vtkmodules.vtkFiltersCore import vtkPolyDataNormals

    n = vtkPolyDataNormals()
    n.SetInputData(poly)
    n.SetFeatureAngle(40.0)
    n.SplittingOn()
    n.ConsistencyOff()   # the loader's winding is kept
    n.AutoOrientNormalsOff()
    n.Update()
    return n.GetOutput()


def _legible(bar) -> None:
    """A scalar bar's title and labels at a fixed readable size (VTK fits the title to the
    bar's width by default: a few pixels high for a narrow bar)."""
    bar.UnconstrainedFontSizeOn()
    for tp in (bar.GetTitleTextProperty(), bar.GetLabelTextProperty()):
        tp.SetFontSize(13)
        tp.ItalicOff()
        tp.ShadowOff()
    bar.GetTitleTextProperty().SetJustificationToRight()


class ViewportSignals(QObject):
    surface_clicked = Signal(object)            # (3,) mm point on the mold
    vent_drag_started = Signal(int)
    vent_dragged = Signal(int, object)          # index, (3,) mm on the mold
    vent_drag_finished = Signal(int, object, object)   # index, old, new
    vent_selected = Signal(int)                 # -1: none
    direction_added = Signal(object)            # (3,) unit vector
    direction_dragged = Signal(int, object)
    direction_drag_finished = Signal(int, object, object)


class _Base:
    def _init_state(self):
        self.signals = ViewportSignals()
        self.mold = None
        self.sheet = None            # (x, faces, fields)
        self.field = "area_stretch"
        self.vents: list[np.ndarray] = []
        self.directions: list[np.ndarray] = []
        self.selected_vent = -1
        self.vent_mode = False
        self.direction_mode = False
        self.selected_direction = -1
        self.show_sheet = True
        self.dark = True
        self.scan = None             # (points (k,3), residual (k,), posed model (V, F) or None)
        self.regions = None          # (F,) int per mold face: the dip that prints it (-1: none), or None
        self.undercut = None         # (F,) per mold face: the fraction a sheet from above cannot reach, or None

    def shown_field(self) -> str:
        """The field the sheet is coloured by: the chosen one when the shown sheet has
        it, else its area stretch (a scrubbed step records only that)."""
        if self.sheet is None or self.field in self.sheet[2]:
            return self.field
        return "area_stretch" if "area_stretch" in self.sheet[2] else next(iter(self.sheet[2]), self.field)


class NullViewport(QLabel, _Base):
    """Stand-in where VTK cannot render in a Qt window (offscreen tests)."""

    def __init__(self, parent=None):
        QLabel.__init__(self, "3D viewport: not available on this display platform\n"
                              "(VTK renders in Qt under a real display or Xvfb)", parent)
        self.setAlignment(Qt.AlignCenter)
        self._init_state()

    def set_mold(self, mold, reset_camera=True): self.mold, self.regions, self.undercut = mold, None, None
    def set_sheet(self, x, faces, fields): self.sheet = None if x is None else (x, faces, fields)
    def set_field(self, name): self.field = name
    def set_vents(self, vents, selected=-1): self.vents, self.selected_vent = [np.asarray(v) for v in vents], selected
    def set_directions(self, dirs): self.directions = list(dirs)
    def set_theme(self, dark): self.dark = dark
    def set_vent_mode(self, on): self.vent_mode = on
    def set_direction_mode(self, on): self.direction_mode = on
    def set_sheet_visible(self, on): self.show_sheet = on
    def set_undercut(self, face_undercut): self.undercut = None if face_undercut is None else np.asarray(face_undercut)
    def set_scan(self, points, residual=None, model=None): self.scan = None if points is None else (points, residual, model)
    def set_regions(self, region): self.regions = None if region is None else np.asarray(region)
    def reset_camera(self): pass
    def render(self): pass
    def finalize(self): pass
    def grab_image(self): return None


def make_viewport(parent=None):
    if vtk_can_render():
        try:
            return Viewport(parent)
        except Exception:  # no OpenGL: keep the application usable
            pass
    return NullViewport(parent)


class Viewport(QWidget, _Base):
    def __init__(self, parent=None):
        QWidget.__init__(self, parent)
        self._init_state()
        import vtkmodules.vtkInteractionStyle  # noqa: F401
        import vtkmodules.vtkRenderingOpenGL2  # noqa: F401
        import vtkmodules.vtkRenderingCore as rc
        from vtkmodules.qt.QVTKRenderWindowInteractor import QVTKRenderWindowInteractor
        from vtkmodules.vtkInteractionStyle import vtkInteractorStyleTrackballCamera

        self.rc = rc
        lay = QVBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        self.vtk_widget = QVTKRenderWindowInteractor(self)
        lay.addWidget(self.vtk_widget)
        self.ren = rc.vtkRenderer()
        self.ren.SetBackground(*BACKGROUND_DARK)
        self.render_window = self.vtk_widget.GetRenderWindow()
        self.render_window.AddRenderer(self.ren)
        self.iren = self.render_window.GetInteractor()
        self.style = vtkInteractorStyleTrackballCamera()
        self.iren.SetInteractorStyle(self.style)
        # observers on the style replace its default handling (we forward when not editing)
        self.style.AddObserver("LeftButtonPressEvent", self._on_press)
        self.style.AddObserver("MouseMoveEvent", self._on_move)
        self.style.AddObserver("LeftButtonReleaseEvent", self._on_release)
        self.picker = rc.vtkCellPicker()
        self.picker.SetTolerance(0.0005)
        self.picker.PickFromListOn()
        self.mold_actor = None
        self.cap_actor = None
        self.cut_actor = None  # the plane an open, ragged base was cut at (translucent)
        self.sheet_actor = None
        self.bar = None
        self.vent_actors: list = []
        self.dir_actors: list = []
        self.frame_actors: list = []
        self.scan_actors: list = []
        self._drag = None
        self._add_bed(110.0)
        self.vtk_widget.Initialize()

    # ---------------------------------------------------------------- scene
    def _add_bed(self, work_area: float):
        import vtkmodules.vtkFiltersSources as fs

        for a in self.frame_actors:
            self.ren.RemoveActor(a)
        self.frame_actors = []
        h = 0.5 * work_area
        plane = fs.vtkPlaneSource()
        plane.SetOrigin(-h - 10, -h - 10, -0.05)
        plane.SetPoint1(h + 10, -h - 10, -0.05)
        plane.SetPoint2(-h - 10, h + 10, -0.05)
        self.frame_actors.append(self._actor(plane, (0.35, 0.37, 0.4), opacity=0.6, pickable=False))
        line = fs.vtkRegularPolygonSource()
        line.SetNumberOfSides(4)
        line.SetRadius(h * np.sqrt(2))
        line.GeneratePolygonOff()
        a2 = self._actor(line, (0.95, 0.75, 0.2), pickable=False)
        a2.RotateZ(45)
        a2.GetProperty().SetLineWidth(2)
        self.frame_actors.append(a2)
        for a in self.frame_actors:
            self.ren.AddActor(a)

    def set_mold(self, mold, reset_camera: bool = True):
        from vtkmodules.util import numpy_support as ns

        self.mold = mold
        self.regions = self.undercut = None
        for a in (self.mold_actor, self.cap_actor, self.cut_actor):
            if a is not None:
                self.ren.RemoveActor(a)
        self.mold_actor = self.cap_actor = self.cut_actor = None
        self.picker.InitializePickList()
        if mold is not None:
            v, f = np.asarray(mold.vertices, float), np.asarray(mold.faces, np.int64)
            normals = vertex_normals(v, f)
            tex = None
            if mold.corner_uv is not None and mold.texture is not None:
                # one vertex per face corner, so UV seams stay sharp
                vv = v[f].reshape(-1, 3)
                poly = polydata(vv, np.arange(len(vv)).reshape(-1, 3))
                uv = np.asarray(mold.corner_uv, float).reshape(-1, 2) % 1.0
                tc = ns.numpy_to_vtk(np.ascontiguousarray(uv), deep=True)
                poly.GetPointData().SetTCoords(tc)
                nn = ns.numpy_to_vtk(np.ascontiguousarray(normals[f].reshape(-1, 3)), deep=True)
                poly.GetPointData().SetNormals(nn)
                img = mold.texture
                step = max(1, int(np.ceil(max(img.shape[:2]) / 2048)))
                tex = texture_of(np.ascontiguousarray(img[::step, ::step]))
            else:
                poly = polydata(v, f)
                if mold.vertex_colors is not None:
                    c = ns.numpy_to_vtk(np.ascontiguousarray(mold.vertex_colors[:, :3], dtype=np.uint8), deep=True)
                    c.SetName("rgb")
                    poly.GetPointData().SetScalars(c)
                poly = _sharp_edged(poly)
            m = self.rc.vtkPolyDataMapper()
            m.SetInputData(poly)
            if mold.vertex_colors is None or tex is not None:
                m.ScalarVisibilityOff()
            a = self.rc.vtkActor()
            a.SetMapper(m)
            if tex is not None:
                a.SetTexture(tex)
            else:
                a.GetProperty().SetColor(0.8, 0.8, 0.78)
            a.GetProperty().SetAmbient(0.25)
            self.ren.AddActor(a)
            self.mold_actor = a
            self.picker.AddPickList(a)
            if np.any(mold.capped_faces):
                # the mesh check's finding made visible: the open base loops it capped (orange edges)
                cap = polydata(v, f[np.asarray(mold.capped_faces, bool)])
                ca = self._actor(cap, (1.0, 0.55, 0.1), pickable=False)
                ca.GetProperty().SetRepresentationToWireframe()
                ca.GetProperty().SetLineWidth(2)
                self.ren.AddActor(ca)
                self.cap_actor = ca
                if mold.base_cut_mm is not None:
                    self.cut_actor = self._cut_plane(v, f[np.asarray(mold.capped_faces, bool)])
                    self.ren.AddActor(self.cut_actor)
        if reset_camera:
            self.reset_camera()
        else:
            self.render()

    def set_sheet(self, x, faces, fields):
        if self.sheet_actor is not None:
            self.ren.RemoveActor(self.sheet_actor)
            self.sheet_actor = None
        if self.bar is not None:
            self.ren.RemoveViewProp(self.bar)
            self.bar = None
        self.sheet = None if x is None else (np.asarray(x, float), np.asarray(faces, np.int64), fields)
        if self.sheet is not None:
            self._build_sheet()
        self.render()

    def _build_sheet(self):
        from vtkmodules.util import numpy_support as ns
        from vtkmodules.vtkRenderingAnnotation import vtkScalarBarActor

        x, f, flds = self.sheet
        n = vertex_normals(x, f)
        if n[:, 2].sum() < 0:
            n = -n
        poly = polydata(x + 0.3 * n, f)
        name = self.shown_field()
        vals = np.asarray(flds.get(name, np.zeros(len(x))), float)
        arr = ns.numpy_to_vtk(np.ascontiguousarray(vals), deep=True)
        arr.SetName(name)
        per_face = len(vals) == len(f) and len(vals) != len(x)   # per-triangle fields (air pockets, a step's stretch)
        (poly.GetCellData() if per_face else poly.GetPointData()).SetScalars(arr)
        import vtkmodules.vtkCommonCore as cc

        lut = cc.vtkLookupTable()
        lo, hi = colour_range(vals)
        lut.SetTableRange(lo, hi)
        lut.SetHueRange(0.66, 0.0)
        lut.SetNanColor(0.85, 0.85, 0.82, 1.0)   # off a field defined only in places (the webs)
        lut.Build()
        m = self.rc.vtkPolyDataMapper()
        m.SetInputData(poly)
        m.SetLookupTable(lut)
        m.SetScalarRange(lo, hi)
        if per_face:
            m.SetScalarModeToUseCellData()
        m.SetResolveCoincidentTopologyToPolygonOffset()
        a = self.rc.vtkActor()
        a.SetMapper(m)
        a.PickableOff()
        a.SetVisibility(self.show_sheet)
        self.ren.AddActor(a)
        self.sheet_actor = a
        bar = vtkScalarBarActor()
        bar.SetLookupTable(lut)
        bar.SetTitle(FIELDS.get(name, name))
        _legible(bar)
        bar.SetNumberOfLabels(4)
        bar.SetWidth(0.08)
        bar.SetHeight(0.5)
        bar.SetVisibility(self.show_sheet)
        self.ren.AddViewProp(bar)
        self.bar = bar

    def set_field(self, name):
        self.field = name
        if self.sheet is not None:
            self.set_sheet(*self.sheet)

    def set_regions(self, region):
        """Colour each mold face by its multi-immersion region (the position of the
        dip that prints it; -1 black: no dip reaches it); None: the mold as loaded."""
        mold = self.mold
        self.set_mold(mold, reset_camera=False)  # rebuilds the actor as loaded (texture back)
        self.regions = None if region is None else np.asarray(region, np.int64)
        if self.regions is None or self.mold_actor is None or len(self.regions) != len(mold.faces):
            return
        col = np.zeros((len(self.regions), 3), np.uint8)
        ok = self.regions >= 0
        col[ok] = (255 * REGION_COLOURS[self.regions[ok] % len(REGION_COLOURS)]).astype(np.uint8)
        self._paint_mold_faces(col, "region")

    def set_undercut(self, face_undercut):
        """Colour the mold red where a sheet coming down cannot reach it
        (face_undercut (m,) in [0,1], sim/thermoforming/undercut.py); None: the
        mold as loaded."""
        self.set_mold(self.mold, reset_camera=False)
        self.undercut = None if face_undercut is None else np.asarray(face_undercut, float)
        if self.undercut is None or self.mold_actor is None or len(self.undercut) != len(self.mold.faces):
            return
        self._paint_mold_faces(undercut_colours(self.undercut), "undercut")

    def _paint_mold_faces(self, colours, name: str) -> None:
        """The mold drawn in one RGB colour (m,3) uint8 per face, its texture off."""
        from vtkmodules.util import numpy_support as ns

        arr = ns.numpy_to_vtk(np.ascontiguousarray(colours), deep=True)
        arr.SetName(name)
        m = self.mold_actor.GetMapper()
        m.GetInput().GetCellData().SetScalars(arr)
        m.ScalarVisibilityOn()
        m.SetScalarModeToUseCellData()
        m.SetColorModeToDirectScalars()
        self.mold_actor.SetTexture(None)
        self.render()

    def set_scan(self, points, residual=None, model=None, max_mm: float = 2.0):
        """A depth scan in the film frame coloured by each point's residual (0 … max_mm,
        blue → red; grey where NaN: neither object nor markers), and the model at
        the found pose as a translucent surface. points None clears it."""
        import vtkmodules.vtkCommonCore as cc
        import vtkmodules.vtkCommonDataModel as dm
        from vtkmodules.util import numpy_support as ns
        from vtkmodules.vtkRenderingAnnotation import vtkScalarBarActor

        for a in self.scan_actors:
            self.ren.RemoveViewProp(a)
        self.scan_actors = []
        self.scan = None if points is None else (points, residual, model)
        if points is None:
            self.render()
            return
        pts = np.ascontiguousarray(points, dtype=np.float64)
        poly = dm.vtkPolyData()
        vp = cc.vtkPoints()
        vp.SetData(ns.numpy_to_vtk(pts, deep=True))
        poly.SetPoints(vp)
        cells = dm.vtkCellArray()
        ids = np.c_[np.ones(len(pts), np.int64), np.arange(len(pts), dtype=np.int64)].ravel()
        cells.SetCells(len(pts), ns.numpy_to_vtkIdTypeArray(ids, deep=True))
        poly.SetVerts(cells)
        r = np.zeros(len(pts)) if residual is None else np.asarray(residual, float)
        arr = ns.numpy_to_vtk(np.ascontiguousarray(r), deep=True)
        arr.SetName("residual_mm")
        poly.GetPointData().SetScalars(arr)
        lut = cc.vtkLookupTable()
        lut.SetTableRange(0.0, max_mm)
        lut.SetHueRange(0.66, 0.0)
        lut.SetNanColor(0.55, 0.55, 0.55, 1.0)
        lut.Build()
        m = self.rc.vtkPolyDataMapper()
        m.SetInputData(poly)
        m.SetLookupTable(lut)
        m.SetScalarRange(0.0, max_mm)
        a = self.rc.vtkActor()
        a.SetMapper(m)
        a.GetProperty().SetPointSize(3)
        a.PickableOff()
        self.scan_actors.append(a)
        bar = vtkScalarBarActor()
        bar.SetLookupTable(lut)
        bar.SetTitle("scan residual (mm)")
        _legible(bar)
        bar.SetNumberOfLabels(3)
        bar.SetWidth(0.08)
        bar.SetHeight(0.4)
        bar.SetPosition(0.02, 0.1)
        self.scan_actors.append(bar)
        if model is not None:
            self.scan_actors.append(self._actor(polydata(np.asarray(model[0], float), np.asarray(model[1], np.int64)),
                                                (0.85, 0.85, 0.8), opacity=0.35, pickable=False))
        for x in self.scan_actors:
            self.ren.AddViewProp(x)
        self._frame(np.array([pts.min(0), pts.max(0)]))

    def set_sheet_visible(self, on):
        self.show_sheet = bool(on)
        for a in (self.sheet_actor, self.bar):
            if a is not None:
                a.SetVisibility(self.show_sheet)
        self.render()

    def _sphere(self, p, r, colour):
        import vtkmodules.vtkFiltersSources as fs

        s = fs.vtkSphereSource()
        s.SetCenter(*p)
        s.SetRadius(r)
        s.SetThetaResolution(16)
        s.SetPhiResolution(12)
        return self._actor(s, colour)

    def _cut_plane(self, v: np.ndarray, cap: np.ndarray):
        """A translucent square in the plane of the base's cap (v (n,3) mm, cap (c,3) faces), a
        quarter wider than the model's footprint: where --base-cut cut the scan."""
        tri = v[cap]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]).sum(axis=0)
        n = n / (np.linalg.norm(n) or 1.0)
        a = np.cross(n, [0.0, 1.0, 0.0] if abs(n[1]) < 0.9 else [1.0, 0.0, 0.0])
        a /= np.linalg.norm(a)
        b = np.cross(n, a)
        half = 0.625 * float(np.ptp(v[:, :2], axis=0).max())
        c = tri.reshape(-1, 3).mean(axis=0)
        corners = np.array([c + half * (sa * a + sb * b) for sa, sb in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
        return self._actor(polydata(corners, np.array([[0, 1, 2], [0, 2, 3]])), (1.0, 0.55, 0.1), opacity=0.3,
                           pickable=False)

    def _actor(self, data, colour, opacity: float | None = None, pickable: bool = True):
        """An actor drawing `data` (a vtkPolyData, or a VTK source read by its output port)
        in one colour (RGB 0..1); pickable=False: clicks go through it."""
        m = self.rc.vtkPolyDataMapper()
        if hasattr(data, "GetOutputPort"):
            m.SetInputConnection(data.GetOutputPort())
        else:
            m.SetInputData(data)
        a = self.rc.vtkActor()
        a.SetMapper(m)
        a.GetProperty().SetColor(*colour)
        if opacity is not None:
            a.GetProperty().SetOpacity(opacity)
        if not pickable:
            a.PickableOff()
        return a

    def _vent_radius(self):
        if self.mold is None:
            return 1.5
        ext = np.ptp(np.asarray(self.mold.vertices), axis=0).max()
        return max(1.0, 0.025 * ext)

    def set_vents(self, vents, selected=-1):
        self.vents = [np.asarray(v, float) for v in vents]
        self.selected_vent = selected
        for a in self.vent_actors:
            self.ren.RemoveActor(a)
        self.vent_actors = []
        r = self._vent_radius()
        for i, p in enumerate(self.vents):
            a = self._sphere(p, r, VENT_SELECTED if i == selected else VENT_COLOUR)
            self.ren.AddActor(a)
            self.vent_actors.append(a)
        self.render()

    def set_directions(self, dirs):
        import vtkmodules.vtkFiltersSources as fs

        self.directions = [np.asarray(d, float) for d in dirs]
        for a in self.dir_actors:
            self.ren.RemoveActor(a)
        self.dir_actors = []
        if self.mold is None:
            self.render()
            return
        b = self.mold.bounds
        c = b.mean(axis=0)
        size = float(np.ptp(b, axis=0).max())
        length = 0.7 * size
        for k, d in enumerate(self.directions):
            src = fs.vtkArrowSource()
            a = self.rc.vtkActor()
            m = self.rc.vtkPolyDataMapper()
            m.SetInputConnection(src.GetOutputPort())
            a.SetMapper(m)
            # the arrow points along the dipping direction at the model's centre, its tip
            # just outside the model (ending at the centre, the head was hidden inside)
            d = d / max(np.linalg.norm(d), 1e-12)
            start = c - d * (length + arrow_clearance(self.mold.vertices, c, d))
            a.SetPosition(*start)
            a.SetScale(length)
            x = np.array([1.0, 0, 0])
            axis = np.cross(x, d)
            ang = np.degrees(np.arccos(np.clip(np.dot(x, d), -1, 1)))
            if np.linalg.norm(axis) < 1e-9:
                axis = np.array([0, 0, 1.0])
            a.RotateWXYZ(ang, *axis)
            a.GetProperty().SetColor(*REGION_COLOURS[k % len(REGION_COLOURS)])  # dip k's region colour
            a.PickableOff()
            self.ren.AddActor(a)
            self.dir_actors.append(a)
        self.render()

    def set_theme(self, dark):
        self.dark = dark
        self.ren.SetBackground(*(BACKGROUND_DARK if dark else BACKGROUND_LIGHT))
        self.render()

    def set_vent_mode(self, on):
        self.vent_mode = bool(on)
        self.vtk_widget.setCursor(Qt.CrossCursor if on else Qt.ArrowCursor)

    def set_direction_mode(self, on):
        self.direction_mode = bool(on)
        self.vtk_widget.setCursor(Qt.PointingHandCursor if on else Qt.ArrowCursor)

    def reset_camera(self):
        """Fixed view: from the front-left, 35° above the horizon, framing the
        mold (or the work area when there is none)."""
        if self.mold is not None:
            b = np.asarray(self.mold.bounds, float)
        elif self.scan is not None:
            b = np.array([np.min(self.scan[0], 0), np.max(self.scan[0], 0)])
        else:
            b = np.array([[-55, -55, 0], [55, 55, 20]], float)
        self._frame(b)

    def _frame(self, b):
        """Camera on the box b (2,3): from the front-left, 35° above the horizon."""
        c = b.mean(axis=0)
        r = 0.5 * float(np.linalg.norm(b[1] - b[0])) or 1.0
        t, az = np.radians(55.0), np.radians(-60.0)
        d = np.array([np.sin(t) * np.cos(az), np.sin(t) * np.sin(az), np.cos(t)])
        cam = self.ren.GetActiveCamera()
        cam.SetFocalPoint(*c)
        cam.SetPosition(*(c + d * r * 4))
        cam.SetViewUp(0, 0, 1)
        cam.SetViewAngle(30)
        self.ren.ResetCamera(*np.column_stack([b[0], b[1]]).ravel())
        self.ren.ResetCameraClippingRange()
        self.render()

    def render(self):
        if self.render_window is not None:
            self.render_window.Render()

    def finalize(self):
        """Release the OpenGL context before the widget goes (else the next
        VTK window in this process aborts)."""
        if self.render_window is not None:
            self.vtk_widget.Finalize()
            self.render_window = None

    # ---------------------------------------------------------------- picking
    def _event_xy(self):
        return self.iren.GetEventPosition()

    def pick_surface(self, x, y):
        """Point on the mold under display pixel (x, y) (VTK: origin bottom-left), or None."""
        if self.mold_actor is None:
            return None
        if self.picker.Pick(x, y, 0, self.ren) and self.picker.GetActor() is self.mold_actor:
            return np.array(self.picker.GetPickPosition())
        return None

    def pick_vent(self, x, y):
        """Index of the vent whose sphere is within a few pixels of (x, y), or -1."""
        best, best_d = -1, 12.0
        for i, p in enumerate(self.vents):
            dx, dy = self.world_to_display(p)
            d = np.hypot(dx - x, dy - y)
            if d < best_d:
                best, best_d = i, d
        return best

    def world_to_display(self, p):
        self.ren.SetWorldPoint(float(p[0]), float(p[1]), float(p[2]), 1.0)
        self.ren.WorldToDisplay()
        q = self.ren.GetDisplayPoint()
        return q[0], q[1]

    def direction_from_point(self, p):
        """The dipping direction that points from surface point p to the model's centre."""
        c = np.asarray(self.mold.bounds, float).mean(axis=0)
        d = c - np.asarray(p, float)
        n = np.linalg.norm(d)
        return d / n if n > 1e-9 else np.array([0.0, 0.0, -1.0])

    def _on_press(self, obj, ev):
        x, y = self._event_xy()
        if self.direction_mode:
            p = self.pick_surface(x, y)
            if p is None:
                self.style.OnLeftButtonDown()
                return
            d = self.direction_from_point(p)
            i = self.selected_direction
            if 0 <= i < len(self.directions):
                self._drag = ("direction", i, self.directions[i].copy(), d)
                self.signals.direction_dragged.emit(i, d)
            else:
                self.signals.direction_added.emit(d)
            return
        if not self.vent_mode:
            self.style.OnLeftButtonDown()
            return
        i = self.pick_vent(x, y)
        if i >= 0:
            self._drag = ("vent", i, self.vents[i].copy(), self.vents[i].copy())
            self.signals.vent_selected.emit(i)
            self.signals.vent_drag_started.emit(i)
            return
        p = self.pick_surface(x, y)
        if p is not None:
            self.signals.surface_clicked.emit(p)

    def _on_move(self, obj, ev):
        if self._drag is None:
            self.style.OnMouseMove()
            return
        x, y = self._event_xy()
        p = self.pick_surface(x, y)
        if p is not None:
            kind, i, old, _ = self._drag
            if kind == "vent":
                self._drag = (kind, i, old, p)
                self.signals.vent_dragged.emit(i, p)
            else:
                d = self.direction_from_point(p)
                self._drag = (kind, i, old, d)
                self.signals.direction_dragged.emit(i, d)

    def _on_release(self, obj, ev):
        if self._drag is None:
            self.style.OnLeftButtonUp()
            return
        kind, i, old, new = self._drag
        self._drag = None
        if np.linalg.norm(new - old) > 1e-9:
            (self.signals.vent_drag_finished if kind == "vent" else self.signals.direction_drag_finished).emit(
                i, old, new)

    def grab_image(self):
        """(H, W, 3) uint8 of the rendered view (vtkWindowToImageFilter)."""
        from vtkmodules.util import numpy_support as ns
        from vtkmodules.vtkRenderingCore import vtkWindowToImageFilter

        self.render_window.Render()
        g = vtkWindowToImageFilter()
        g.SetInput(self.render_window)
        g.ReadFrontBufferOff()
        g.Update()
        img = g.GetOutput()
        w, h, _ = img.GetDimensions()
        a = ns.vtk_to_numpy(img.GetPointData().GetScalars()).reshape(h, w, -1)[::-1, :, :3]
        return np.ascontiguousarray(a)
