"""Child process of test_droplets_view.py, on an X display (Xvfb): the live drops view on
rain-on-glass with a scripted mouse drag (synthesised VTK mouse events), rendered to a PNG;
what the parent checks goes to a JSON file. Not collected (no test_ prefix).

usage: python _drops_view_case.py OUT_DIR [FRAMES]"""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np


def main(out: Path, frames: int) -> None:
    import vtkmodules.vtkIOImage as io
    from vtkmodules.vtkInteractionStyle import vtkInteractorStyleTrackballCamera

    from fabsim import _core
    from fabsim.sim.droplets.inputs import DropletInputs
    from fabsim.sim.droplets.view import DropsView, vtk_modules

    rc = vtk_modules()   # loads the OpenGL2 factory: a window made before it is an abstract one

    _core.set_num_threads(1)
    win = rc.vtkRenderWindow()
    win.SetMultiSamples(0)
    win.SetSize(900, 700)
    ren = rc.vtkRenderer()
    win.AddRenderer(ren)
    iren = rc.vtkRenderWindowInteractor()
    iren.SetRenderWindow(win)
    iren.SetInteractorStyle(vtkInteractorStyleTrackballCamera())
    view = DropsView(DropletInputs(scene="rain-on-glass", drops=24), ren, iren)
    iren.Initialize()
    win.Render()
    t = math.radians(view.scene.notes["tilt_deg"])
    up = np.array([0.0, math.cos(t), math.sin(t)])
    s_row = 2.0   # the drag's row on the plate, mm up the slope
    path = [np.array([x, 0.0, 0.0]) + s_row * up for x in np.linspace(-7.5, 7.0, 25)]
    disp = [view.world_to_display(p) for p in path]

    def mouse(event, xy):
        iren.SetEventInformation(int(round(xy[0])), int(round(xy[1])), 0, 0)
        iren.InvokeEvent(event)

    drag_frames = frames // 3
    for f in range(frames):   # the drag over the first third, then the wiper catches up and rests
        if f == 0:
            mouse("LeftButtonPressEvent", disp[0])
        elif f <= drag_frames:
            mouse("MouseMoveEvent", disp[min(len(disp) - 1, f * len(disp) // drag_frames)])
        if f == drag_frames:
            mouse("LeftButtonReleaseEvent", disp[-1])
        view.advance()
    win.Render()
    w2i = rc.vtkWindowToImageFilter()
    w2i.SetInput(win)
    w2i.Update()
    png = io.vtkPNGWriter()
    png.SetFileName(str(out / "view.png"))
    png.SetInputConnection(w2i.GetOutputPort())
    png.Write()
    m = view.sim.mesh
    dv = m.drop_of_vertex
    c, R, size = view.wiper.box()
    corners = [c + R @ (size * np.array(s) / 2) for s in np.ndindex(2, 2, 2) for s in [np.array(s) * 2 - 1]]
    blade = _core.DropSolids()
    b = view.sim.solids.blade(view.wiper.k)
    blade.add_blade(b["center"], b["axes"], b["half_extents"], b["rounding"])
    depth = float(np.min(blade.signed_distance(m.V))) if m.n_vertices else 0.0
    centroids = [m.V[dv == d].mean(0) for d in range(m.n_drops)]
    # up to 60 vertices of each drop: a drop dripping off the edge stretches into a thin neck,
    # so its centroid need not lie on the drop's pixels, but its vertices do
    samples = [m.V[dv == d][:: max(1, int(np.count_nonzero(dv == d)) // 60)] for d in range(m.n_drops)]
    facts = dict(frames=frames, target_end=view.wiper.to_center(path[-1]).tolist(), wiper_center=c.tolist(),
                 wiper_center_display=view.world_to_display(c),
                 wiper_corners_display=[view.world_to_display(p) for p in corners],
                 drop_centroids_display=[view.world_to_display(p) for p in centroids],
                 drop_vertices_display=[[view.world_to_display(p) for p in vs] for vs in samples],
                 closest_vertex_to_wiper_mm=depth, image_size=list(win.GetSize()), live=view.report())
    win.Finalize()
    (out / "facts.json").write_text(json.dumps(facts, default=float))


if __name__ == "__main__":
    main(Path(sys.argv[1]), int(sys.argv[2]) if len(sys.argv) > 2 else 120)
