"""`fabsim gui [--project P] [--screenshot FILE] [--emulate]`: the desktop application.

--emulate starts the device panel connected to the stage and bath emulators
(pseudo-terminals in this process; --time-scale, 20 by default).

--screenshot FILE opens the window (with --project P when given), renders it,
saves FILE (PNG) and exits; it prints one JSON line on stdout with the image
size, the viewport's rectangle and where the camera puts the model
(`model_rect`: the bounding box of the model's projected vertices, image
pixels, x right and y down from the top-left corner).
Without a display it starts a private Xvfb when one is installed.
"""
from __future__ import annotations

import argparse
import json
import os
import sys

from fabsim.app.gui.xvfb import start_xvfb, stop_xvfb, xvfb_available
from fabsim.devices.common import TIME_SCALE_RANGE
from fabsim.sim.errors import InputError
from fabsim.sim.files import atomic_output_file, check_output_file


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="fabsim gui", description="The fabsim desktop application (PySide6 + VTK).")
    add_gui_arguments(p)
    return p


def _window_size(text: str) -> str:
    """--size WxH: checked here, so a bad value is argparse's one-line error (returned unchanged)."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WxH in pixels, e.g. 1400x900 (got '{text}')") from None
    if not (0 < w <= 16384 and 0 < h <= 16384):
        raise argparse.ArgumentTypeError(f"expected WxH with 1..16384 pixels each (got '{text}')")
    return text


def add_gui_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("project_file", nargs="?", help="a .fabsim project to open")
    p.add_argument("--project", default=None, help="a .fabsim project to open (same as the positional argument)")
    p.add_argument("--model", default=None, help="a model file to import at start")
    p.add_argument("--screenshot", default=None, metavar="FILE", help="render the window to FILE (PNG) and exit")
    p.add_argument("--size", default="1400x900", type=_window_size, help="window size WxH (screenshots)")
    p.add_argument("--theme", choices=["dark", "light"], default=None, help="colour theme")
    p.add_argument("--emulate", action="store_true",
                   help="start connected to the stage and bath emulators (pseudo-terminals, in this process)")
    p.add_argument("--time-scale", type=float, default=20.0,
                   help="with --emulate: emulated time runs this many times faster (20, as `fabsim device`)")


def run(args) -> int:
    if args.screenshot:  # a --screenshot that cannot be written is found before the window opens
        try:
            check_output_file(args.screenshot, "--screenshot")
        except InputError as exc:
            sys.stderr.write(f"fabsim gui: error: {exc.one_line()}\n")
            return 2
    xvfb = None
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) and not os.environ.get("QT_QPA_PLATFORM"):
        if args.screenshot and xvfb_available():
            xvfb, display = start_xvfb(exit_with_last_client=True)
            os.environ["DISPLAY"] = display
        else:
            sys.stderr.write("fabsim gui: error: no display (set DISPLAY, or run under xvfb-run -a)\n")
            return 2
    try:
        rc = _run(args)
    except BaseException:
        if xvfb is not None:
            stop_xvfb(xvfb)
        raise
    if xvfb is not None:
        # our own display: stop (and reap) it, then leave without Qt's teardown, which
        # would report the closed X connection; the PNG and the settings are written
        sys.stdout.flush()
        sys.stderr.flush()
        stop_xvfb(xvfb)
        os._exit(rc)
    return rc


def _run(args) -> int:
    from PySide6.QtWidgets import QApplication

    from fabsim.app.gui.window import MainWindow

    app = QApplication.instance() or QApplication([sys.argv[0]])
    app.setApplicationName("fabsim")
    app.setOrganizationName("fabsim")
    shot = args.screenshot
    win = MainWindow(restore_layout=shot is None)
    if args.theme:
        win.set_theme(args.theme == "dark")
    if shot:
        w, h = (int(v) for v in args.size.lower().split("x"))
        win.resize(w, h)
    proj = args.project or args.project_file
    steps = ((proj, win.open_project), (args.model, win.import_model))
    for given, step in steps:
        if given and not step(given):
            sys.stderr.write(f"fabsim gui: error: {win.messages[-1][1]}\n")
            if shot:  # closed, so that its temporary run folder goes too
                win.project.dirty = False
                win.close()
                return 2
    win.show()
    if getattr(args, "emulate", False):
        low, high = TIME_SCALE_RANGE
        if not (low <= args.time_scale <= high):
            sys.stderr.write(f"fabsim gui: error: --time-scale must be between {low:g} and {high:g} "
                             f"(got {args.time_scale})\n")
            return 2
        win.device_panel.emulate(args.time_scale)
        if shot:  # the screenshot shows the connected session
            import time

            end = time.perf_counter() + 10.0
            while win.device_panel.snapshot["state"] != "ready" and time.perf_counter() < end:
                app.processEvents()
                time.sleep(0.02)
    if shot:
        info = take_screenshot(win, shot)
        if info["platform"] in ("offscreen", "minimal"):
            sys.stderr.write("fabsim gui: warning: QT_QPA_PLATFORM=offscreen: VTK cannot render in a Qt window "
                             "there, the viewport is a placeholder (unset it; Xvfb is started when needed)\n")
        print(json.dumps(info), flush=True)
        win.project.dirty = False
        win.close()
        return 0
    win.offer_recovery()
    return app.exec()


def _settle(app, n=10):
    import time

    for _ in range(n):
        app.processEvents()
        time.sleep(0.02)


def take_screenshot(win, path) -> dict:
    """Render `win` to a PNG (screen.grabWindow, the VTK area included under
    X/Xvfb) and say where the viewport and the model are in it."""
    import numpy as np
    from PySide6.QtCore import QPoint
    from PySide6.QtWidgets import QApplication

    app = QApplication.instance()
    _settle(app)
    win.viewport.reset_camera()
    win.viewport.render()
    _settle(app)
    screen = win.screen() or app.primaryScreen()
    pix = screen.grabWindow(win.winId())
    with atomic_output_file(path, "--screenshot") as tmp:
        if not pix.save(str(tmp), "PNG"):
            raise OSError(f"cannot write {path}")
    vp = win.viewport
    tl = vp.mapTo(win, QPoint(0, 0))
    dpr = pix.devicePixelRatio() or 1.0
    info = {"file": str(path), "image_size": [pix.width(), pix.height()],
            "viewport_rect": [int(tl.x() * dpr), int(tl.y() * dpr), int(vp.width() * dpr), int(vp.height() * dpr)],
            "model_rect": None, "platform": app.platformName(),
            "devices": {k: win.device_panel.snapshot.get(k) for k in ("state", "emulated", "ports")}}
    mold = win.project.mold
    if mold is not None and hasattr(vp, "world_to_display"):
        v = np.asarray(mold.vertices)
        v = v[:: max(1, len(v) // 5000)]  # the projected vertices' bounding box: the model's silhouette
        pts = [vp.world_to_display(c) for c in v]
        rw, rh = vp.render_window.GetSize()
        sx, sy = vp.width() * dpr / max(rw, 1), vp.height() * dpr / max(rh, 1)
        xs = [info["viewport_rect"][0] + x * sx for x, _ in pts]
        ys = [info["viewport_rect"][1] + (rh - y) * sy for _, y in pts]
        info["model_rect"] = [int(min(xs)), int(min(ys)), int(max(xs) - min(xs)), int(max(ys) - min(ys))]
    return info


def main(argv=None) -> int:
    return run(build_parser().parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
