"""A private Xvfb display for headless VTK-in-Qt (screenshots, tests).

VTK renders inside a Qt window only on a real X display or Xvfb, not under
QT_QPA_PLATFORM=offscreen (see ../shared/STACK.md). Debian packages: xvfb,
libxcb-icccm4, libxcb-keysyms1, libxcb-cursor0 (Qt's xcb platform does not start
without it; `make test` installs them when apt-get is there).
"""
from __future__ import annotations

import os
import shutil
import subprocess
import time
from pathlib import Path


def xvfb_available() -> bool:
    return shutil.which("Xvfb") is not None


def start_xvfb(size: str = "1600x1000x24", timeout_s: float = 10.0, exit_with_last_client: bool = False):
    """Start Xvfb on a free display number; returns (process, ':N').
    exit_with_last_client: Xvfb ends by itself when its last client disconnects
    (for a process that uses the display until it exits).
    Raises RuntimeError when Xvfb is missing or does not come up."""
    exe = shutil.which("Xvfb")
    if exe is None:
        raise RuntimeError("Xvfb is not installed (Debian: apt-get install xvfb libxcb-icccm4 libxcb-keysyms1 libxcb-cursor0)")
    for n in range(90, 190):
        if Path(f"/tmp/.X{n}-lock").exists() or Path(f"/tmp/.X11-unix/X{n}").exists():
            continue
        proc = subprocess.Popen([exe, f":{n}", "-screen", "0", size, "-nolisten", "tcp",
                                 "-terminate" if exit_with_last_client else "-noreset"],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout_s:
            if proc.poll() is not None:
                break  # display taken meanwhile: try the next number
            if Path(f"/tmp/.X11-unix/X{n}").exists():
                return proc, f":{n}"
            time.sleep(0.05)
        if proc.poll() is None:
            proc.terminate()
            proc.wait(5)
    raise RuntimeError("could not start Xvfb on any display :90-:189")


def stop_xvfb(proc) -> None:
    if proc is not None and proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:
            proc.kill()


def have_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
