"""Pipelines off the UI thread: a QThread that calls one pipeline function with
progress and cancel callbacks and reports back through Qt signals (queued to
the UI thread). The pipelines check `cancel()` every step, so Cancel takes
effect within one step (well under a second on the GUI's job sizes). Pause
holds the worker inside its progress callback until resumed or cancelled."""
from __future__ import annotations

import threading
import traceback
from typing import Callable

from PySide6.QtCore import QThread, Signal
from fabsim.sim.errors import Cancelled, FabsimError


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
        self._running = threading.Event()   # cleared while paused
        self._running.set()

    def cancel(self) -> None:
        self._cancel.set()
        self._running.set()  # a paused job wakes up to see the cancel

    def pause(self) -> None:
        """Hold the job at its next progress report (the pipelines report every
        step), so a pause needs no support from the pipeline."""
        self._running.clear()

    def resume(self) -> None:
        self._running.set()

    def is_paused(self) -> bool:
        return not self._running.is_set()

    def _progress(self, f, m) -> None:
        self.progressed.emit(float(f), str(m))
        while not self._running.wait(0.05):
            pass

    def is_cancelled(self) -> bool:
        return self._cancel.is_set()

    def run(self) -> None:  # noqa: D401 - QThread entry

        try:
            result = self.job(self._progress, self._cancel.is_set)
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
