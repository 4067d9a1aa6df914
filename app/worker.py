"""Pipelines off the UI thread: a QThread that calls one pipeline function with
progress and cancel callbacks and reports back through Qt signals (queued to
the UI thread). The pipelines check `cancel()` every step, so Cancel takes
effect within one step (well under a second on the GUI's job sizes)."""
from __future__ import annotations

import threading
import traceback
from typing import Callable

from PySide6.QtCore import QThread, Signal


class PipelineWorker(QThread):
    """Runs `job(progress, cancel) -> result` in its own thread.

    progressed(float fraction, str message)
    succeeded(object result)
    failed(str message)          one line (FabsimError.one_line) or the exception
    cancelled()
    """

    progressed = Signal(float, str)
    succeeded = Signal(object)
    failed = Signal(str)
    cancelled = Signal()

    def __init__(self, job: Callable, name: str = "job", parent=None):
        super().__init__(parent)
        self.job = job
        self.name = name
        self._cancel = threading.Event()

    def cancel(self) -> None:
        self._cancel.set()

    def is_cancelled(self) -> bool:
        return self._cancel.is_set()

    def run(self) -> None:  # noqa: D401 - QThread entry
        from fabsim.sim.errors import Cancelled, FabsimError

        try:
            result = self.job(lambda f, m: self.progressed.emit(float(f), str(m)), self._cancel.is_set)
        except Cancelled:
            self.cancelled.emit()
            return
        except FabsimError as exc:
            self.failed.emit(exc.one_line())
            return
        except Exception as exc:  # a bug: show it, keep the UI alive
            self.failed.emit(f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=4)}")
            return
        if self._cancel.is_set():
            self.cancelled.emit()
        else:
            self.succeeded.emit(result)
