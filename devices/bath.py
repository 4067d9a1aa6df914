"""Driver for the bath / vacuum-former controller (devices/PROTOCOL.md).

One Arduino board runs resources/firmware/bath_controller: a heater (the bath's
heating rod, thesis §3.4, 30 °C; or the former's sheet heater, §4.5, 5 min),
a temperature sensor, the vacuum pump relay and a heating timer. The protocol is
ASCII lines: each command gets exactly one `OK ...` or `ERR n text` line; lines
starting with `!` are events (watchdog, over-temperature, sensor fault, timer
done, boot). A line that is none of these is reported as malformed and ignored,
as is a second reply to one command. Events and malformed lines are kept in
BoundedLogs (the first DEVICE_LOG_KEEP of each go to on_event, then one
'flood' event).
"""
from __future__ import annotations

import math
import threading
import time
from typing import Callable

from fabsim.devices.common import BoundedLog, DEVICE_LOG_KEEP, DeviceError, SerialLink, SimClock

ERRORS = {1: "unknown command", 2: "bad number", 3: "value out of range", 4: "sensor fault: heater refused",
          5: "line too long", 6: "over-temperature latched: send STOP first"}


# events after which the controller's outputs are off (PROTOCOL.md §2): a job cannot go on
FAULT_EVENTS = ("! WATCHDOG", "! OVERTEMP", "! SENSOR", "! BOOT")


def parse_fields(text: str) -> dict:
    """'T=29.84 SP=30.00 HEAT=1' -> {'T': 29.84, 'SP': 30.0, 'HEAT': 1.0}; strings stay strings;
    `nan`/`inf` (the firmware prints T=nan with no sensor reading) -> None."""
    out = {}
    for tok in text.split():
        k, sep, v = tok.partition("=")
        if not sep or not k:
            raise ValueError(f"bad field '{tok}'")
        try:
            x = float(v)
        except ValueError:
            out[k] = v
            continue
        out[k] = x if math.isfinite(x) else None
    return out


class BathController:
    def __init__(self, port, baudrate: int = 115200, timeout_s: float = 2.0,
                 on_event: Callable[[str, dict], None] | None = None, clock: SimClock | None = None):
        self.port = port
        self.baudrate = baudrate
        self.timeout_s = float(timeout_s)
        self.on_event = on_event or (lambda kind, data: None)
        self.clock = clock or SimClock(1.0)
        self.ser = None
        self.ident: str | None = None
        self.role: str | None = None
        self.events = BoundedLog(DEVICE_LOG_KEEP)
        self.malformed = BoundedLog(DEVICE_LOG_KEEP)
        self.port_lost: str | None = None
        self.last_status: dict | None = None
        self._cv = threading.Condition()
        self._lock = threading.Lock()
        self._reply: str | None = None
        self._waiting = False
        self._link: SerialLink | None = None
        self.fault_event: str | None = None   # the first FAULT_EVENTS line since the job started listening

    def _name(self) -> str:
        return self.port if isinstance(self.port, str) else "bath controller"

    def connect(self) -> str:
        self._link = SerialLink(self.port, self.baudrate, "bath-reader", self._handle, self._lost, self._bad,
                                write_timeout_s=self.timeout_s)
        self.ser = self._link.open()
        reply = self.command("ID?")
        f = reply.split()
        if len(f) < 3 or f[0] != "ID":
            raise DeviceError("protocol", f"{self._name()}: not a fabsim bath controller (ID? -> '{reply}')")
        self.ident = " ".join(f[1:3])
        try:
            self.role = parse_fields(" ".join(f[3:])).get("ROLE", "BATH") if len(f) > 3 else "BATH"
        except ValueError as exc:
            raise DeviceError("protocol", f"{self._name()}: bad ID? reply '{reply}' ({exc})") from None
        return self.ident

    def close(self) -> None:
        if self._link is not None:
            self._link.close()

    def _lost(self, why: str) -> None:
        with self._cv:
            self.port_lost = why
            self._cv.notify_all()
        self.on_event("port_lost", {"device": "bath", "why": why})

    def _bad(self, raw: bytes) -> None:
        self._keep(self.malformed, "malformed", raw.decode("ascii", "backslashreplace"))

    def _keep(self, log: BoundedLog, kind: str, line: str) -> None:
        said = log.append(line)
        if said == "forward":
            self.on_event(kind, {"device": "bath", "line": line})
        elif said == "flood":
            self.on_event("flood", {"device": "bath", "what": kind, "logged": log.keep,
                                    "note": f"more than {log.keep} {kind} lines: the rest are only counted"})

    def counts(self) -> dict:
        """What the controller sent unasked, for the job log's end."""
        return {"events": self.events.total, "malformed": self.malformed.total}

    def listen(self, on_event: Callable[[str, dict], None]) -> None:
        """Send events to `on_event` from now on (a job's log), with bounds of its own."""
        self.on_event = on_event
        self.events.new_listener()
        self.malformed.new_listener()
        self.fault_event = None

    def check_events(self) -> None:
        """DeviceError('bath') when the controller reported switching its outputs off
        (watchdog, over-temperature, sensor fault, a reboot) since the job started."""
        if self.fault_event is not None:
            raise DeviceError("bath", f"{self._name()}: the controller reported '{self.fault_event}': its heater, "
                              "timer and pump are off")

    def _handle(self, line: str, raw: bytes) -> None:
        """One printable line from the link (SerialLink): an event, the answer awaited, or malformed."""
        if line.startswith("!"):
            if self.fault_event is None and line.startswith(FAULT_EVENTS):
                self.fault_event = line
            self._keep(self.events, "bath_event", line)
            return
        if line.startswith("OK") or line.startswith("ERR "):
            with self._cv:
                if not self._waiting or self._reply is not None:  # unasked, or a second reply
                    self._bad(raw)
                    return
                self._reply = line
                self._cv.notify_all()
            return
        self._bad(raw)

    def command(self, cmd: str, timeout_s: float | None = None) -> str:
        """Send one command; returns the text after OK; DeviceError on ERR/timeout/port loss."""
        timeout = self.timeout_s if timeout_s is None else timeout_s
        with self._lock:
            if self.port_lost:
                raise DeviceError("port_lost", f"{self._name()}: port lost ({self.port_lost})")
            with self._cv:
                self._reply = None
                self._waiting = True
            try:
                self._link.write((cmd + "\n").encode("ascii"))
            except Exception as exc:
                self.port_lost = f"write failed: {' '.join(str(exc).split()) or type(exc).__name__}"
                self.on_event("port_lost", {"device": "bath", "why": self.port_lost})
                raise DeviceError("port_lost", f"{self._name()}: port lost ({self.port_lost})") from None
            end = time.perf_counter() + timeout
            with self._cv:
                while self._reply is None and not self.port_lost:
                    left = end - time.perf_counter()
                    if left <= 0:
                        break
                    self._cv.wait(min(left, 0.05))
                reply, self._reply, self._waiting = self._reply, None, False
            if reply is None:
                if self.port_lost:
                    raise DeviceError("port_lost", f"{self._name()}: port lost ({self.port_lost})")
                noise = f", meanwhile {self.malformed.total} malformed lines" if self.malformed.total else ""
                raise DeviceError("timeout", f"{self._name()}: no answer to '{cmd}' within {timeout:g} s{noise}")
            if reply.startswith("ERR"):
                f = reply.split(maxsplit=2)
                code = int(f[1]) if len(f) > 1 and f[1].isdigit() else 0
                raise DeviceError("error", f"{self._name()}: '{cmd}' -> ERR {code} "
                                  f"{ERRORS.get(code, f[2] if len(f) > 2 else 'unknown error')}")
            return reply[2:].strip()

    # ------------------------------------------------------------ commands
    def status(self) -> dict:
        """{'T': °C, 'SP': °C, 'HEAT': 0/1, 'VAC': 0/1, 'TIMER': s left, 'FAULT': 'NONE'|...}"""
        reply = self.command("S?")
        if not reply.startswith("S "):
            raise DeviceError("protocol", f"{self._name()}: bad status reply '{reply}'")
        try:
            st = parse_fields(reply[2:])
        except ValueError as exc:
            raise DeviceError("protocol", f"{self._name()}: bad status reply '{reply}' ({exc})") from None
        if "T" not in st or not (st["T"] is None or isinstance(st["T"], float)):
            raise DeviceError("protocol", f"{self._name()}: status without a temperature: '{reply}'")
        self.last_status = st
        return st

    def temperature(self) -> float:
        return float(self.status()["T"])

    def set_point(self, celsius: float) -> None:
        self.command(f"SP {celsius:.2f}")

    def heater(self, on: bool) -> None:
        self.command(f"HEAT {1 if on else 0}")

    def vacuum(self, on: bool) -> None:
        self.command(f"VAC {1 if on else 0}")

    def timer(self, seconds: float) -> None:
        self.command(f"TIMER {seconds:.1f}")

    def watchdog(self, seconds: float) -> None:
        self.command(f"WD {seconds:.1f}")

    def stop(self) -> None:
        self.command("STOP")

    def safe_off(self) -> list[str]:
        """Heater and pump off; never raises (for fault handling)."""
        try:
            self.stop()
            return ["bath STOP (heater and pump off)"]
        except DeviceError as exc:
            return [f"bath STOP failed: {exc} (the firmware watchdog switches the outputs off)"]
