"""Shared pieces of the device layer: the clock jobs and emulators agree on,
the errors a device reports, and the serial line link both drivers read with.

`SimClock(scale)` runs simulated time `scale` times faster than the wall clock
(scale 1 for real hardware). Emulators compute motion and temperatures from
`clock.now()`; jobs wait with `clock.sleep()`; so a 20 s activation wait takes
20 s on the machine and 0.2 s against the emulators at scale 100. Response
timeouts (a device must answer a command) are always wall-clock.
"""
from __future__ import annotations

import collections
import errno
import math
import os
import threading
import time

from fabsim.sim.errors import FabsimError

# how much faster than the wall clock an emulated device's time may run (--time-scale):
# below 1/1000 a dip's waits become days, above 500 the emulators' threads cannot keep up
TIME_SCALE_RANGE = (1e-3, 500.0)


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


def json_ready(obj):
    """`obj` (dicts, lists, tuples, numbers, ...) with every non-finite float as
    None, so json.dumps writes null and never the invalid NaN/Infinity."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: json_ready(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_ready(v) for v in obj]
    return obj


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


class BoundedLog:
    """The last `keep` items of what a device sends unasked (messages, events,
    malformed lines): a device flooding them must not grow memory. `total`
    counts every item, `dropped` those no longer kept. `append` says whether to
    forward the item to the job log (the first `keep` since `new_listener()`)
    and, once, when the first one beyond that arrives (say so, then stay quiet)."""

    def __init__(self, keep: int):
        self._items: collections.deque = collections.deque(maxlen=keep)
        self.keep = keep
        self.total = 0
        self._forwarded = 0
        self._flood_said = False

    def new_listener(self, already: int = 0) -> None:
        """A new job log listens: it gets its own first `keep` items, of which
        `already` it was given another way (what was said while connecting)."""
        self._forwarded, self._flood_said = min(max(already, 0), self.keep), False

    @property
    def dropped(self) -> int:
        return self.total - len(self._items)

    def append(self, item) -> str:
        """'forward' for the first `keep` items, 'flood' for the next one, '' after that."""
        self._items.append(item)
        self.total += 1
        if self._forwarded < self.keep:
            self._forwarded += 1
            return "forward"
        if not self._flood_said:
            self._flood_said = True
            return "flood"
        return ""

    def __iter__(self):
        return iter(list(self._items))

    def __len__(self) -> int:
        return len(self._items)

    def __getitem__(self, i):
        return list(self._items)[i]

    def summary(self) -> dict:
        return {"total": self.total, "kept": len(self._items), "dropped": self.dropped}


# Device lines kept, and forwarded to the job log, per kind. A sane GRBL sends a
# few messages per job; this many of one kind means the device is misbehaving.
DEVICE_LOG_KEEP = 200

# The longest line either protocol sends is a GRBL status report or settings
# line (< 100 characters; the bath's replies < 80); twice what GRBL's own
# 80-character line buffer holds is a generous bound. A longer run without a
# line end is noise or a wrong baud rate: it is cut, reported once, and dropped
# up to the next line end, so it cannot grow memory.
MAX_LINE_BYTES = 256

# Every read on the port returns after this long, so the reader notices a
# close; writes give up after the device's reply timeout.
READ_POLL_S = 0.05


def printable_line(raw: bytes) -> str | None:
    """One line off the wire (without its line end) as text: ASCII, stripped of
    surrounding blanks; None when it is not printable ASCII (line noise, a
    wrong baud rate), '' for a blank line. Both drivers' protocols are
    printable ASCII (devices/PROTOCOL.md), so anything else is malformed."""
    try:
        line = raw.decode("ascii").strip()
    except UnicodeDecodeError:
        return None
    if not all(32 <= ord(c) < 127 for c in line):
        return None
    return line


class SerialLink:
    """The port of one line-oriented device. `open()` takes a port name (any
    pyserial URL) or an already-open serial object; a reader thread splits what
    arrives into lines; each printable one (`printable_line`) goes to
    on_line(line str, raw bytes without its CR/LF), blank ones are dropped, and
    any other to on_malformed(raw bytes). A failing read, or a port found
    closed, is reported once to on_lost(why). A run of more than
    MAX_LINE_BYTES without a line end (a device streaming garbage) goes to
    on_malformed once, cut, and the rest of it up to the next line end is
    dropped. Reads return every READ_POLL_S; a write that the port does not take
    within `write_timeout_s` fails (DeviceError 'port_lost')."""

    def __init__(self, port, baudrate: int, thread_name: str, on_line, on_lost, on_malformed,
                 write_timeout_s: float = 2.0):
        self.port, self.baudrate, self.thread_name = port, baudrate, thread_name
        self.write_timeout_s = write_timeout_s
        self.on_line, self.on_lost, self.on_malformed = on_line, on_lost, on_malformed
        self.ser = None
        self._reader: threading.Thread | None = None
        self._closing = False

    def open(self):
        import serial

        if isinstance(self.port, str):
            try:
                # exclusive: a second sender on the port would answer our lines' oks
                self.ser = serial.serial_for_url(self.port, baudrate=self.baudrate, timeout=READ_POLL_S,
                                                 write_timeout=self.write_timeout_s, exclusive=True)
            except (serial.SerialException, OSError, ValueError, OverflowError) as exc:
                # pyserial repeats the port and the errno in its text: say the port once, then why
                code = getattr(exc, "errno", None)
                why = os.strerror(code) if isinstance(code, int) else " ".join(str(exc).split())
                if code in (errno.EAGAIN, errno.EWOULDBLOCK) and "lock" in str(exc):
                    why = "in use by another program, or given twice"
                raise DeviceError("port_lost", f"{self.port}: cannot open the serial port ({why})") from None
        else:
            self.ser = self.port
            # a port opened elsewhere may block forever on read or write
            if getattr(self.ser, "timeout", READ_POLL_S) is None:
                self.ser.timeout = READ_POLL_S
            if getattr(self.ser, "write_timeout", 0) is None:
                self.ser.write_timeout = self.write_timeout_s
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

    def write(self, data: bytes) -> None:
        """Hand `data` to the port within the write timeout; raises whatever the
        port raises (the driver reports it as the port lost). No flush: tcdrain
        has no timeout, and a wedged USB adapter would hang it."""
        n = self.ser.write(data)
        if n is not None and n != len(data):
            raise OSError(f"wrote {n} of {len(data)} bytes")

    def _read_loop(self) -> None:
        buf = b""
        skipping = False   # inside an over-long line: drop up to its end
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
                if skipping:
                    skipping = False
                    continue
                if len(raw) > MAX_LINE_BYTES:
                    self.on_malformed(raw[:80] + b"... (a line of %d bytes)" % len(raw))
                    continue
                self._deliver(raw.rstrip(b"\r"))
            if len(buf) > MAX_LINE_BYTES:
                if not skipping:
                    self.on_malformed(buf[:80] + b"... (over %d bytes without a line end)" % MAX_LINE_BYTES)
                skipping = True
                buf = b""

    def _deliver(self, raw: bytes) -> None:
        line = printable_line(raw)
        if line is None:
            self.on_malformed(raw)
        elif line:
            self.on_line(line, raw)


class PtyEmulator:
    """The wire side of a device emulator: a pseudo-terminal whose slave end the
    drivers open like a serial port, and a thread that reads what the host
    writes. Subclasses give `_tick(t)` (advance the simulated device to clock
    time t), `_receive(data, t)` (bytes from the host) and `_on_start()` (what
    the board prints after it boots); both run under `self._lock`.

    Fault hooks shared by the emulators: `answering = False` (the firmware
    hangs), `malformed_every = N` (every N-th line out is preceded by the
    subclass' MALFORMED burst), `inject(data)` (raw bytes to the host),
    `flood(data)` (a hostile device repeating bytes as fast as the host reads
    them) and `_close()` (the cable is pulled)."""

    THREAD_NAME = "emulator"
    POLL_S = 0.005
    MALFORMED = b"#@!garbage\r\n"
    FLOOD_PER_POLL = 4     # flood writes per poll: a few thousand lines a second, more than 115200 baud carries

    def _init_wire(self) -> None:
        self.answering = True
        self.malformed_every = 0
        self._n_out = 0
        self._flood: bytes | None = None
        self._flood_rest = b""     # the part of a flood line the host's buffer did not take yet
        self.flooded = 0           # flood repetitions written
        self._stop = threading.Event()
        self._lock = threading.RLock()
        self.master = self.slave = None
        self.port: str | None = None
        self._thread: threading.Thread | None = None

    def start(self):
        import os
        import tty

        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        self.port = os.ttyname(self.slave)
        self._thread = threading.Thread(target=self._run, name=self.THREAD_NAME, daemon=True)
        self._thread.start()
        self._on_start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._close()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    def _close(self) -> None:
        import os

        for attr in ("slave", "master"):
            fd = getattr(self, attr)
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
                setattr(self, attr, None)

    def inject(self, data: bytes) -> None:
        """Send raw bytes to the host (noise, a cut status report, ...)."""
        self._out(data)

    def flood(self, data: bytes | None) -> None:
        """From now on send `data` again and again, interleaved with the
        firmware's own lines, as fast as the host takes it (b"ok\r\n": stray
        answers; a run without a line end: an endless line); None stops."""
        with self._lock:
            self._flood = data or None

    def _flood_some(self) -> None:
        import os
        import select

        fd = self.master
        if fd is None or self._flood is None:
            return
        for _ in range(self.FLOOD_PER_POLL):
            try:
                if not select.select([], [fd], [], 0)[1]:
                    return
                data = self._flood_rest or self._flood
                n = os.write(fd, data)
            except OSError:
                return
            self._flood_rest = data[n:]
            if not self._flood_rest:
                self.flooded += 1

    def _out(self, data: bytes) -> None:
        import os

        fd = self.master
        if fd is None:
            return
        try:
            if self._flood_rest:   # finish the cut flood line first: the firmware's line stays whole
                os.write(fd, self._flood_rest)
                self._flood_rest = b""
            os.write(fd, data)
        except OSError:
            pass

    def _line(self, text: str) -> None:
        if not self.answering:
            return
        self._n_out += 1
        if self.malformed_every and self._n_out % self.malformed_every == 0:
            self._out(self.MALFORMED)
        self._out(text.encode("ascii") + b"\r\n")

    def _run(self) -> None:
        import os
        import select

        while not self._stop.is_set():
            fd = self.master
            if fd is None:  # the cable is pulled: the device itself goes on
                with self._lock:
                    self._tick(self.clock.now())
                self._stop.wait(self.POLL_S)
                continue
            try:
                r, _, _ = select.select([fd], [], [], self.POLL_S)
            except (OSError, ValueError):
                r = []
            data = b""
            if r:
                try:
                    data = os.read(fd, 1024)
                except OSError:
                    data = b""
            with self._lock:
                t = self.clock.now()
                self._tick(t)
                self._receive(data, t)
                self._flood_some()
