"""Headless preview images (VTK offscreen, EGL/Mesa, no X server, no Qt).

`render_preview` shows the mold in light grey with the formed, textured sheet
on it, seen from above; `render_mesh_preview` shows one coloured mesh. The
appearance texture of the formed sheet is computed elsewhere; this only draws.
If VTK cannot make an offscreen OpenGL context a RuntimeError carries VTK's own
reason, and the caller turns it into a report warning.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

# camera tilt from straight down (degrees) and azimuth about z
CAMERA_TILT_DEG = 35.0
CAMERA_AZIMUTH_DEG = -60.0
# the sheet is drawn this far above the surface along its normals so it never
# z-fights with the mold it lies on
SHEET_LIFT_MM = 0.3


def _vtk():
    import vtkmodules.vtkRenderingOpenGL2  # noqa: F401  registers the OpenGL factories
    import vtkmodules.vtkCommonCore as cc
    import vtkmodules.vtkCommonDataModel as dm
    import vtkmodules.vtkIOImage as io
    import vtkmodules.vtkRenderingCore as rc
    from vtkmodules.util import numpy_support as ns

    return cc, dm, rc, io, ns


def polydata(vertices: np.ndarray, faces: np.ndarray):
    """vtkPolyData of a triangle mesh: vertices (n,3) mm, faces (m,3) indices."""
    cc, dm, rc, io, ns = _vtk()
    pts = cc.vtkPoints()
    pts.SetData(ns.numpy_to_vtk(np.ascontiguousarray(vertices, dtype=np.float64), deep=True))
    f = np.asarray(faces, dtype=np.int64)
    cells = dm.vtkCellArray()
    offsets = np.arange(0, 3 * len(f) + 1, 3, dtype=np.int64)
    cells.SetData(
        ns.numpy_to_vtkIdTypeArray(offsets, deep=True),
        ns.numpy_to_vtkIdTypeArray(np.ascontiguousarray(f.reshape(-1)), deep=True),
    )
    poly = dm.vtkPolyData()
    poly.SetPoints(pts)
    poly.SetPolys(cells)
    return poly


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(n,3) unit area-weighted vertex normals (zero for unused vertices)."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    n = np.zeros_like(v)
    for j in range(3):
        np.add.at(n, f[:, j], fn)
    ln = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, ln, out=np.zeros_like(n), where=ln > 0)


class _ErrorLog:
    """Collects VTK's error/warning text so a failure can say why."""

    def __init__(self):
        cc = _vtk()[0]
        self.window = cc.vtkStringOutputWindow()
        self.previous = cc.vtkOutputWindow.GetInstance()
        cc.vtkOutputWindow.SetInstance(self.window)

    def text(self) -> str:
        return " ".join(self.window.GetOutput().split())[:500]

    def close(self):
        _vtk()[0].vtkOutputWindow.SetInstance(self.previous)


def _render(path_png, actors, bounds: np.ndarray, size, tilt_deg=CAMERA_TILT_DEG, azimuth_deg=CAMERA_AZIMUTH_DEG):
    """Render actors offscreen into a PNG; bounds (2,3) frame the camera."""
    _render_views(path_png, [(actors, (tilt_deg, azimuth_deg), None)], bounds, size)


def _aim(cam, ren, bounds: np.ndarray, tilt_deg: float, azimuth_deg: float) -> None:
    """Point the camera at the bounds' centre from `tilt_deg` off straight down
    (beyond 90: from below the bed) at `azimuth_deg` about z."""
    centre = bounds.mean(axis=0)
    radius = 0.5 * float(np.linalg.norm(bounds[1] - bounds[0])) or 1.0
    t, az = np.radians(tilt_deg), np.radians(azimuth_deg)
    direction = np.array([np.sin(t) * np.cos(az), np.sin(t) * np.sin(az), np.cos(t)])
    cam.SetFocalPoint(*centre)
    cam.SetPosition(*(centre + direction * radius * 4.0))
    cam.SetViewUp(0.0, 0.0, 1.0) if 1 < tilt_deg < 179 else cam.SetViewUp(0.0, 1.0, 0.0)
    cam.SetViewAngle(30.0)
    ren.ResetCamera(*np.column_stack([bounds[0], bounds[1]]).ravel())
    ren.ResetCameraClippingRange()


def _render_views(path_png, panels, bounds: np.ndarray, size):
    """Render panels side by side in one PNG of `size` (width, height) pixels,
    each (actors, (tilt_deg, azimuth_deg), caption or None); bounds (2,3) frame
    every panel's camera."""
    cc, dm, rc, io, ns = _vtk()
    log = _ErrorLog()
    try:
        # EGL directly, not the process-wide VTK_DEFAULT_OPENGL_WINDOW switch:
        # that would also make the GUI's Qt-embedded VTK windows EGL, and abort
        import vtkmodules.vtkRenderingOpenGL2 as ogl

        win = ogl.vtkEGLRenderWindow()
        win.SetOffScreenRendering(1)
        win.SetSize(int(size[0]), int(size[1]))
        k = len(panels)
        for i, (actors, (tilt, az), caption) in enumerate(panels):
            ren = rc.vtkRenderer()
            ren.SetBackground(1.0, 1.0, 1.0)
            ren.SetViewport(i / k, 0.0, (i + 1) / k, 1.0)
            for a in actors:
                ren.AddActor(a)
            if caption:
                ren.AddViewProp(_caption(caption))
            win.AddRenderer(ren)
            _aim(ren.GetActiveCamera(), ren, bounds, tilt, az)
        if hasattr(win, "SupportsOpenGL") and not win.SupportsOpenGL():
            raise RuntimeError(f"VTK cannot create an offscreen OpenGL render window: {log.text() or 'no reason given'}")
        win.Render()
        _write_window_png(win, path_png, log, rc, io)
    finally:
        log.close()


def _caption(text: str):
    """A line of dark text in the top left corner of a view."""
    import vtkmodules.vtkRenderingFreeType  # noqa: F401  registers the text renderer
    import vtkmodules.vtkRenderingCore as rc

    t = rc.vtkTextActor()
    t.SetInput(text)
    t.GetTextProperty().SetFontSize(16)
    t.GetTextProperty().SetColor(0.1, 0.1, 0.1)
    t.SetPosition(10, 10)
    return t


def _write_window_png(win, path_png, log, rc, io) -> None:
    grab = rc.vtkWindowToImageFilter()
    grab.SetInput(win)
    grab.ReadFrontBufferOff()
    grab.Update()
    img = grab.GetOutput()
    if img is None or img.GetNumberOfPoints() == 0:
        raise RuntimeError(f"VTK rendered no image: {log.text() or 'no reason given'}")
    Path(path_png).parent.mkdir(parents=True, exist_ok=True)
    writer = io.vtkPNGWriter()
    writer.SetFileName(str(path_png))
    writer.SetInputData(img)
    writer.Write()
    win.Finalize()
    if not Path(path_png).is_file():
        raise RuntimeError(f"VTK could not write {path_png}: {log.text() or 'no reason given'}")


def texture_of(image_rgb: np.ndarray):
    """vtkTexture of an (H,W,3) uint8 RGB image in image order (row 0 = top, v = 1)."""
    cc, dm, rc, io, ns = _vtk()
    img = np.ascontiguousarray(np.asarray(image_rgb, dtype=np.uint8)[::-1])  # VTK row 0 is the bottom (t = 0)
    h, w = img.shape[:2]
    data = dm.vtkImageData()
    data.SetDimensions(w, h, 1)
    arr = ns.numpy_to_vtk(img.reshape(-1, 3), deep=True, array_type=cc.VTK_UNSIGNED_CHAR)
    arr.SetName("rgb")
    data.GetPointData().SetScalars(arr)
    tex = rc.vtkTexture()
    tex.SetInputData(data)
    tex.InterpolateOn()
    return tex


def textured_actor(poly, uv: np.ndarray, image_rgb: np.ndarray):
    """vtkActor of the polydata `poly` textured with image_rgb (H,W,3) uint8 at
    its points' uv (n,2) (v = 1 is image row 0), with the previews' lighting."""
    cc, dm, rc, io, ns = _vtk()
    tc = ns.numpy_to_vtk(np.ascontiguousarray(uv, dtype=np.float64), deep=True)
    tc.SetName("uv")
    poly.GetPointData().SetTCoords(tc)
    mapper = rc.vtkPolyDataMapper()
    mapper.SetInputData(poly)
    actor = rc.vtkActor()
    actor.SetMapper(mapper)
    actor.SetTexture(texture_of(image_rgb))
    actor.GetProperty().SetAmbient(0.35)
    actor.GetProperty().SetDiffuse(0.75)
    return actor


def render_preview(
    path_png: str | Path,
    mold,
    sheet_vertices: np.ndarray,
    sheet_faces: np.ndarray,
    sheet_uv: np.ndarray,
    sheet_texture: np.ndarray,
    size=(1024, 768),
) -> None:
    """Render the mold (light grey) with the formed, textured sheet on it.

    path_png        output PNG
    mold            MoldMesh (vertices mm, faces), or None for no mold
    sheet_vertices  (n,3) mm formed sheet
    sheet_faces     (m,3) int
    sheet_uv        (n,2) in [0,1] texture coordinates (v = 1 is image row 0)
    sheet_texture   (H,W,3) uint8 appearance after forming
    size            (width, height) pixels
    Camera tilted CAMERA_TILT_DEG from straight down. Raises RuntimeError with
    VTK's reason when no offscreen render window can be made.
    """
    cc, dm, rc, io, ns = _vtk()
    sv = np.asarray(sheet_vertices, dtype=np.float64)
    sf = np.asarray(sheet_faces, dtype=np.int64)
    uv = np.asarray(sheet_uv, dtype=np.float64)
    if uv.shape != (len(sv), 2):
        raise ValueError(f"sheet_uv must be ({len(sv)},2), got {uv.shape}")
    n = vertex_normals(sv, sf)
    if n[:, 2].sum() < 0:  # lift towards the viewer (upwards), whatever the sheet's winding
        n = -n
    sa = textured_actor(polydata(sv + SHEET_LIFT_MM * n, sf), uv, sheet_texture)
    sa.GetMapper().SetResolveCoincidentTopologyToPolygonOffset()
    actors = [sa]
    pts = [sv]
    if mold is not None:
        mm = rc.vtkPolyDataMapper()
        mm.SetInputData(polydata(mold.vertices, mold.faces))
        ma = rc.vtkActor()
        ma.SetMapper(mm)
        ma.GetProperty().SetColor(0.82, 0.82, 0.82)
        actors.append(ma)
        pts.append(np.asarray(mold.vertices))
    allp = np.concatenate(pts)
    _render(path_png, actors, np.stack([allp.min(axis=0), allp.max(axis=0)]), size)


def render_mesh_preview(
    path_png: str | Path,
    vertices: np.ndarray,
    faces: np.ndarray,
    vertex_colors: np.ndarray | None = None,
    size=(512, 384),
) -> None:
    """Render one mesh, coloured per vertex ((n,3) uint8 or float in [0,1]) or light grey."""
    cc, dm, rc, io, ns = _vtk()
    v = np.asarray(vertices, dtype=np.float64)
    poly = polydata(v, faces)
    mapper = rc.vtkPolyDataMapper()
    mapper.SetInputData(poly)
    actor = rc.vtkActor()
    actor.SetMapper(mapper)
    if vertex_colors is not None:
        c = np.asarray(vertex_colors)
        if c.shape != (len(v), 3):
            raise ValueError(f"vertex_colors must be ({len(v)},3), got {c.shape}")
        if not np.issubdtype(c.dtype, np.integer):
            c = np.clip(np.round(c * 255.0), 0, 255)
        arr = ns.numpy_to_vtk(np.ascontiguousarray(c.astype(np.uint8)), deep=True, array_type=cc.VTK_UNSIGNED_CHAR)
        arr.SetName("rgb")
        poly.GetPointData().SetScalars(arr)
        mapper.SetColorModeToDirectScalars()
        mapper.ScalarVisibilityOn()
    else:
        mapper.ScalarVisibilityOff()
        actor.GetProperty().SetColor(0.82, 0.82, 0.82)
    _render(path_png, [actor], np.stack([v.min(axis=0), v.max(axis=0)]), size)


def render_textured_mesh(path_png: str | Path, vertices: np.ndarray, faces: np.ndarray, corner_uv: np.ndarray,
                         texture_rgb: np.ndarray, size=(800, 600)) -> None:
    """Render one mesh with a texture: vertices (n,3) mm, faces (m,3), corner_uv
    (m,3,2) per face corner (v = 1 is image row 0), texture_rgb (H,W,3) uint8 (e.g.
    a baked appearance). The corners are split so a UV seam keeps both sides' UVs."""
    cc, dm, rc, io, ns = _vtk()
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    uv = np.asarray(corner_uv, dtype=np.float64)
    if uv.shape != (len(f), 3, 2):
        raise ValueError(f"corner_uv must be ({len(f)},3,2), got {uv.shape}")
    poly = polydata(v[f].reshape(-1, 3), np.arange(3 * len(f)).reshape(-1, 3))
    actor = textured_actor(poly, uv.reshape(-1, 2), texture_rgb)
    actor.GetMapper().ScalarVisibilityOff()
    _render(path_png, [actor], np.stack([v.min(axis=0), v.max(axis=0)]), size)


def face_coloured_actor(vertices: np.ndarray, faces: np.ndarray, face_rgb: np.ndarray, cull_back: bool = False):
    """A vtkActor of a triangle mesh coloured per face: face_rgb (m,3) uint8.
    cull_back: faces seen from behind are not drawn (a closed mold seen from
    below the bed shows only its down-facing outside)."""
    cc, dm, rc, io, ns = _vtk()
    poly = polydata(vertices, faces)
    c = np.asarray(face_rgb)
    if c.shape != (len(faces), 3):
        raise ValueError(f"face_rgb must be ({len(faces)},3), got {c.shape}")
    arr = ns.numpy_to_vtk(np.ascontiguousarray(c.astype(np.uint8)), deep=True, array_type=cc.VTK_UNSIGNED_CHAR)
    arr.SetName("rgb")
    poly.GetCellData().SetScalars(arr)
    mapper = rc.vtkPolyDataMapper()
    mapper.SetInputData(poly)
    mapper.SetScalarModeToUseCellData()
    mapper.SetColorModeToDirectScalars()
    mapper.ScalarVisibilityOn()
    mapper.SetResolveCoincidentTopologyToPolygonOffset()
    actor = rc.vtkActor()
    actor.SetMapper(mapper)
    actor.GetProperty().SetAmbient(0.3)
    actor.GetProperty().SetDiffuse(0.75)
    if cull_back:
        actor.GetProperty().BackfaceCullingOn()
    return actor


def render_views(path_png: str | Path, panels: list, points: np.ndarray, size=(1400, 600)) -> None:
    """Render panels side by side into one PNG: each panel (actors, (tilt_deg
    from straight down, beyond 90 from below; azimuth_deg about z), caption
    text or None), its actors e.g. face_coloured_actor's; points (k,3) mm frame
    every panel's camera. Raises RuntimeError with VTK's reason when no
    offscreen window can be made."""
    p = np.asarray(points, dtype=np.float64)
    _render_views(path_png, panels, np.stack([p.min(axis=0), p.max(axis=0)]), size)
