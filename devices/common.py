"""Shared pieces of the device layer: the clock jobs and emulators agree on,
the errors a device reports, and the serial line link both drivers read with.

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


class SerialLink:
    """The port of one line-oriented device. `open()` takes a port name (any
    pyserial URL) or an already-open serial object; a reader thread splits what
    arrives into lines and hands each, without its CR/LF, to on_line(raw bytes).
    A failing read, or a port found closed, is reported once to on_lost(why);
    1 kB without a line end (a device streaming garbage) goes to on_malformed."""

    def __init__(self, port, baudrate: int, thread_name: str, on_line, on_lost, on_malformed):
        self.port, self.baudrate, self.thread_name = port, baudrate, thread_name
        self.on_line, self.on_lost, self.on_malformed = on_line, on_lost, on_malformed
        self.ser = None
        self._reader: threading.Thread | None = None
        self._closing = False

    def open(self):
        import serial

        if isinstance(self.port, str):
            try:
                self.ser = serial.serial_for_url(self.port, baudrate=self.baudrate, timeout=0.05)
            except (serial.SerialException, OSError, ValueError) as exc:
                raise DeviceError("port_lost", f"cannot open {self.port}: {' '.join(str(exc).split())}") from None
        else:
            self.ser = self.port
        self._reader = threading.Thread(target=self._read_loop, name=self.thread_name, daemon=True)
        self._reader.start()
        return self.ser

    def close(self) -> None:
        self._closing = True
        if self.ser is not None:
            try:
                self.ser.close()
            except Exception:
                pass
        if self._reader is not None:
            self._reader.join(timeout=1.0)

    def _read_loop(self) -> None:
        buf = b""
        while not self._closing:
            try:
                chunk = self.ser.read(self.ser.in_waiting or 1)
            except Exception as exc:  # SerialException, OSError (EIO when the pty closes), TypeError on close
                if not self._closing:
                    self.on_lost(f"read failed: {' '.join(str(exc).split()) or type(exc).__name__}")
                return
            if not chunk:
                # pyserial on a closed pty master can return b'' forever; check the fd
                if getattr(self.ser, "is_open", True) is False and not self._closing:
                    self.on_lost("port closed")
                    return
                continue
            buf += chunk
            while b"\n" in buf:
                raw, buf = buf.split(b"\n", 1)
                self.on_line(raw.rstrip(b"\r"))
            if len(buf) > 1024:
                self.on_malformed(buf[:80])
                buf = b""
