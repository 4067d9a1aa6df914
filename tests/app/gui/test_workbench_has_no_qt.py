"""app/workbench is the GUI's Qt-free layer (the project, its runs, the scrubber,
the device and calibration jobs): every module of it imports in a
Python where PySide6 cannot be imported (a meta-path finder refuses it), as on a
machine without the GUI extra installed."""
from __future__ import annotations

import subprocess
import sys
import textwrap

BLOCKED_QT = textwrap.dedent("""
    import importlib, importlib.abc, pkgutil, sys

    class NoQt(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in ("PySide6", "shiboken6"):
                raise ImportError(f"{name} is blocked: app/workbench must not need Qt")
            return None

    sys.meta_path.insert(0, NoQt())
    try:
        import PySide6  # noqa: F401
    except ImportError:
        pass
    else:
        raise SystemExit("the finder did not block PySide6")
    import fabsim.app.workbench as wb
    names = sorted(m.name for m in pkgutil.iter_modules(wb.__path__))
    for n in names:
        importlib.import_module(f"fabsim.app.workbench.{n}")
    qt = sorted(m for m in sys.modules if m.split(".")[0] in ("PySide6", "shiboken6"))
    assert not qt, qt
    print(" ".join(names))
""")


def test_every_workbench_module_imports_without_pyside6():
    r = subprocess.run([sys.executable, "-c", BLOCKED_QT], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    names = r.stdout.split()
    # the modules the GUI's models live in (a listing that found nothing would prove nothing)
    assert {"project", "runs", "scrubber", "device_control", "calibration_job"} <= set(names), names
