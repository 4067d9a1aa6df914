"""Shared pieces of the device layer: the clock jobs and emulators agree on,
and the errors a device reports.

`SimClock(scale)` runs simulated time `scale` times faster than the wall clock
(scale 1 for real hardware). Emulators compute motion and temperatures from
`clock.now()`; jobs wait with `clock.sleep()`; so a 20 s activation wait takes
20 s on the machine and 0.2 s against the emulators at scale 100. Response
timeouts (a device must answer a command) are always wall-clock.
"""
from __future__ import annotations

import threading
import time

from fabsim.sim.errors import FabsimError


class SimClock:
    """Simulated seconds = scale × wall seconds since creation."""

    def __init__(self, scale: float = 1.0):
        if not (scale > 0):
            raise ValueError("clock scale must be > 0")
        self.scale = float(scale)
        self._t0 = time.perf_counter()

    def now(self) -> float:
        return (time.perf_counter() - self._t0) * self.scale

    def sleep(self, sim_s: float, stop: threading.Event | None = None) -> bool:
        """Sleep sim_s simulated seconds; returns False early when `stop` is set."""
        wall = max(0.0, sim_s) / self.scale
        if stop is None:
            time.sleep(wall)
            return True
        return not stop.wait(wall)

    def wall(self, sim_s: float) -> float:
        return sim_s / self.scale


class DeviceError(FabsimError):
    """A device fault: the port is gone, the device did not answer, it raised an
    alarm, or a reading is out of range. `kind` is a short machine-readable tag
    ('port_lost', 'timeout', 'alarm', 'error', 'temperature', 'stopped', ...)."""

    def __init__(self, kind: str, message: str):
        self.kind = kind
        super().__init__(message)


class StopRequested(DeviceError):
    def __init__(self, message: str = "stop pressed"):
        super().__init__("stopped", message)
