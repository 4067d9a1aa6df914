"""A linear-stage driver speaking GRBL 1.1 over pyserial (thesis §3.4: the
dipping machine's vertical linear motor; §4.5: the vacuum former's clamp).

Protocol (GRBL 1.1 interface doc): on connect or soft reset GRBL prints a
welcome banner `Grbl 1.1h ['$' for help]`; every line sent is answered with
`ok` or `error:N`; `ALARM:N` comes unsolicited; `?`, `!`, `~`, 0x18 and 0x85
are real-time characters (no line end, no `ok`): `?` is answered by one status
report `<State|MPos:x,y,z|FS:f,s|...>`; `!` feed hold, `~` cycle start/resume,
0x18 soft reset, 0x85 jog cancel. Streaming is character counting (GRBL's RX
buffer holds 128 bytes: the host keeps the bytes of unanswered lines ≤ 127) or
send-response (one line in flight).

Everything the device sends is parsed by one reader thread; a line that is not
GRBL (noise, a cut status report) is reported through `on_event('malformed',
...)`, counted in `malformed`, and otherwise ignored: it is never fatal. A lost
port (read/write fails, the pty closes) fails every pending and later call with
DeviceError('port_lost'). What the device sends unasked (`messages`,
`malformed`) is kept in BoundedLogs: the first DEVICE_LOG_KEEP of each kind go
to on_event, then one 'flood' event, then only the count grows.

Settings: `$$` is answered by `$n=value` lines and then `ok` (interface.md); an
`ok` before any setting line is not that answer and is ignored. A job uses only
settings the controller reported, checked against SETTING_RANGES
(`setting(n)` raises DeviceError('settings') naming the setting and its value):
a real machine's limits are never assumed.
"""
from __future__ import annotations

import collections
import re
import threading
import time
from dataclasses import dataclass
from typing import Callable

from fabsim.devices.common import BoundedLog, DEVICE_LOG_KEEP, DeviceError, SerialLink, SimClock, StopRequested

RX_BUFFER_SIZE = 128

# GRBL 1.1 doc/csv/error_codes_en_US.csv: code -> (short, description)
ERROR_CODES = {
    1: ("Expected command letter", "G-code words consist of a letter and a value. Letter was not found."),
    2: ("Bad number format", "Missing the expected G-code word value or numeric value format is not valid."),
    3: ("Invalid statement", "Grbl '$' system command was not recognized or supported."),
    4: ("Value < 0", "Negative value received for an expected positive value."),
    5: ("Setting disabled", "Homing cycle failure. Homing is not enabled via settings."),
    6: ("Value < 3 usec", "Minimum step pulse time must be greater than 3usec."),
    7: ("EEPROM read fail. Using defaults", "An EEPROM read failed. Auto-restoring affected EEPROM to default values."),
    8: ("Not idle", "Grbl '$' command cannot be used unless Grbl is IDLE. Ensures smooth operation during a job."),
    9: ("G-code lock", "G-code commands are locked out during alarm or jog state."),
    10: ("Homing not enabled", "Soft limits cannot be enabled without homing also enabled."),
    11: ("Line overflow", "Max characters per line exceeded. Received command line was not executed."),
    12: ("Step rate > 30kHz", "Grbl '$' setting value cause the step rate to exceed the maximum supported."),
    13: ("Check Door", "Safety door detected as opened and door state initiated."),
    14: ("Line length exceeded", "Build info or startup line exceeded EEPROM line length limit. Line not stored."),
    15: ("Travel exceeded", "Jog target exceeds machine travel. Jog command has been ignored."),
    16: ("Invalid jog command", "Jog command has no '=' or contains prohibited g-code."),
    17: ("Setting disabled", "Laser mode requires PWM output."),
    20: ("Unsupported command", "Unsupported or invalid g-code command found in block."),
    21: ("Modal group violation", "More than one g-code command from same modal group found in block."),
    22: ("Undefined feed rate", "Feed rate has not yet been set or is undefined."),
    23: ("Invalid gcode ID:23", "G-code command in block requires an integer value."),
    24: ("Invalid gcode ID:24", "More than one g-code command that requires axis words found in block."),
    25: ("Invalid gcode ID:25", "Repeated g-code word found in block."),
    26: ("Invalid gcode ID:26", "No axis words found in block for g-code command or current modal state which requires them."),
    27: ("Invalid gcode ID:27", "Line number value is invalid."),
    28: ("Invalid gcode ID:28", "G-code command is missing a required value word."),
    29: ("Invalid gcode ID:29", "G59.x work coordinate systems are not supported."),
    30: ("Invalid gcode ID:30", "G53 only allowed with G0 and G1 motion modes."),
    31: ("Invalid gcode ID:31", "Axis words found in block when no command or current modal state uses them."),
    32: ("Invalid gcode ID:32", "G2 and G3 arcs require at least one in-plane axis word."),
    33: ("Invalid gcode ID:33", "Motion command target is invalid."),
    34: ("Invalid gcode ID:34", "Arc radius value is invalid."),
    35: ("Invalid gcode ID:35", "G2 and G3 arcs require at least one in-plane offset word."),
    36: ("Invalid gcode ID:36", "Unused value words found in block."),
    37: ("Invalid gcode ID:37", "G43.1 dynamic tool length offset is not assigned to configured tool length axis."),
    38: ("Invalid gcode ID:38", "Tool number greater than max supported value."),
}

# GRBL 1.1 doc/csv/alarm_codes_en_US.csv
ALARM_CODES = {
    1: ("Hard limit", "Hard limit has been triggered. Machine position is likely lost due to sudden halt. "
        "Re-homing is highly recommended."),
    2: ("Soft limit", "Soft limit alarm. G-code motion target exceeds machine travel. Machine position retained. "
        "Alarm may be safely unlocked."),
    3: ("Abort during cycle", "Reset while in motion. Machine position is likely lost due to sudden halt. "
        "Re-homing is highly recommended."),
    4: ("Probe fail", "Probe fail. Probe is not in the expected initial state before starting probe cycle."),
    5: ("Probe fail", "Probe fail. Probe did not contact the workpiece within the programmed travel."),
    6: ("Homing fail", "Homing fail. The active homing cycle was reset."),
    7: ("Homing fail", "Homing fail. Safety door was opened during homing cycle."),
    8: ("Homing fail", "Homing fail. Pull off travel failed to clear limit switch. Try increasing pull-off "
        "setting or check wiring."),
    9: ("Homing fail", "Homing fail. Could not find limit switch within search distances. Try increasing max "
        "travel, decreasing pull-off distance, or check wiring."),
    10: ("Homing fail", "Homing fail: the second switch of a dual-motor axis did not trigger within the search "
         "distance after the first; check its wiring and the trigger distance."),
}

# the settings fabsim reads (GRBL 1.1 $-settings)
SETTING_NAMES = {
    0: "step pulse, us", 1: "step idle delay, ms", 2: "step port invert mask", 3: "direction port invert mask",
    4: "step enable invert", 5: "limit pins invert", 6: "probe pin invert", 10: "status report mask",
    11: "junction deviation, mm", 12: "arc tolerance, mm", 13: "report inches", 20: "soft limits",
    21: "hard limits", 22: "homing cycle", 23: "homing dir invert mask", 24: "homing feed, mm/min",
    25: "homing seek, mm/min", 26: "homing debounce, ms", 27: "homing pull-off, mm", 30: "max spindle speed",
    31: "min spindle speed", 32: "laser mode", 100: "x steps/mm", 101: "y steps/mm", 102: "z steps/mm",
    110: "x max rate, mm/min", 111: "y max rate, mm/min", 112: "z max rate, mm/min",
    120: "x acceleration, mm/s^2", 121: "y acceleration, mm/s^2", 122: "z acceleration, mm/s^2",
    130: "x max travel, mm", 131: "y max travel, mm", 132: "z max travel, mm",
}

# What a setting must be before fabsim plans with it (GRBL 1.1 settings.md;
# GRBL itself accepts 0 for each): (lowest, lowest allowed?) — rates, accelerations,
# travels and steps/mm divide, a zero or a negative would plan nonsense.
_FLOAT32_MAX = 3.4028235e38   # GRBL stores settings as 32-bit floats
SETTING_RANGES = {n: (0.0, False) for n in (24, 25, 100, 101, 102, 110, 111, 112, 120, 121, 122, 130, 131, 132)}
SETTING_RANGES[27] = (0.0, True)
MOTION_SETTINGS = (112, 122, 132)    # what planning a Z move reads: max rate, acceleration, travel
HOMING_SETTINGS = (25, 132)          # and a homing cycle's timeout: seek rate, travel

STATES = ("Idle", "Run", "Hold", "Jog", "Alarm", "Door", "Check", "Home", "Sleep")

_BANNER = re.compile(r"^Grbl (\d+\.\d+[a-z]?)\s*\['\$' for help\]\s*$")
_SETTING = re.compile(r"^\$(\d+)=(-?\d+(?:\.\d*)?)$")
_NUM = r"-?\d+(?:\.\d*)?"


def error_message(code: int) -> str:
    short, desc = ERROR_CODES.get(code, ("Unknown error", "not in the GRBL 1.1 error table"))
    return f"error:{code} {short}: {desc}"


def alarm_message(code: int) -> str:
    short, desc = ALARM_CODES.get(code, ("Unknown alarm", "not in the GRBL 1.1 alarm table"))
    return f"ALARM:{code} {short}: {desc}"


@dataclass
class GrblStatus:
    state: str                      # Idle, Run, Hold, Jog, Alarm, Door, Check, Home, Sleep
    substate: int | None = None     # Hold:0 (complete) / Hold:1 (decelerating), Door:n
    mpos: tuple | None = None       # machine position, mm
    wpos: tuple | None = None       # work position, mm (MPos - WCO)
    feed_mm_min: float | None = None
    buffer: tuple | None = None     # Bf: planner blocks free, RX bytes free
    pins: str = ""                  # Pn: X,Y,Z limit, P probe, D door, H hold, R reset, S start
    wco: tuple | None = None
    raw: str = ""
    t_wall: float = 0.0

    @property
    def z(self) -> float | None:
        if self.mpos is not None:
            return self.mpos[2]
        return None if self.wpos is None else self.wpos[2]


def parse_status(line: str, last_wco: tuple | None = None) -> GrblStatus:
    """`<Idle|MPos:0.000,0.000,-1.000|FS:0,0|Pn:Z>` -> GrblStatus. ValueError if malformed."""
    if not (line.startswith("<") and line.endswith(">")):
        raise ValueError("not a status report")
    fields = line[1:-1].split("|")
    st = fields[0].split(":")
    if st[0] not in STATES:
        raise ValueError(f"unknown state '{st[0]}'")
    s = GrblStatus(state=st[0], substate=int(st[1]) if len(st) > 1 and st[1].isdigit() else None, raw=line,
                   wco=last_wco, t_wall=time.perf_counter())

    def nums(text: str) -> tuple:
        parts = text.split(",")
        if not all(re.fullmatch(_NUM, p) for p in parts):
            raise ValueError(f"bad numbers '{text}'")
        return tuple(float(p) for p in parts)

    for f in fields[1:]:
        key, _, val = f.partition(":")
        if key in ("MPos", "WPos", "WCO"):
            xyz = nums(val)
            if len(xyz) < 3:   # fabsim drives Z, the third
                raise ValueError(f"{key} with {len(xyz)} axes")
            setattr(s, {"MPos": "mpos", "WPos": "wpos", "WCO": "wco"}[key], xyz)
        elif key in ("FS", "F"):
            s.feed_mm_min = nums(val)[0]
        elif key == "Bf":
            s.buffer = tuple(int(v) for v in nums(val))
        elif key == "Pn":
            s.pins = val
        elif key in ("Ln", "Ov", "A"):
            pass
        else:
            raise ValueError(f"unknown field '{key}'")
    if s.mpos is None and s.wpos is None:
        raise ValueError("no position")
    if s.wco is not None:
        if s.mpos is None:
            s.mpos = tuple(w + o for w, o in zip(s.wpos, s.wco))
        elif s.wpos is None:
            s.wpos = tuple(m - o for m, o in zip(s.mpos, s.wco))
    return s


class GrblStage:
    """One GRBL controller on a serial port; the stage moves along Z (mm, machine
    coordinates: after homing Z = -pull-off at the top, travel is negative).

    `port`: a device path or pyserial URL, or an open serial object.
    `on_event(kind, data)`: every banner, alarm, message, malformed line and
    port loss, for the job log. `timeout_s`: how long a command may wait for its
    `ok` (wall clock). `clock`: converts simulated motion durations to wall time
    (SimClock(1) for hardware).
    """

    def __init__(self, port, baudrate: int = 115200, timeout_s: float = 2.0,
                 on_event: Callable[[str, dict], None] | None = None, clock: SimClock | None = None,
                 streaming: str = "count"):
        if streaming not in ("count", "sync"):
            raise ValueError("streaming must be 'count' (character counting) or 'sync' (send-response)")
        self.port = port
        self.baudrate = baudrate
        self.timeout_s = float(timeout_s)
        self.on_event = on_event or (lambda kind, data: None)
        self.clock = clock or SimClock(1.0)
        self.streaming = streaming
        self.ser = None
        self.version: str | None = None
        self.settings: dict[int, float] = {}
        self.status: GrblStatus | None = None
        self.alarm: int | None = None
        self.messages = BoundedLog(DEVICE_LOG_KEEP)   # [MSG:...] and other bracketed push messages
        self.malformed = BoundedLog(DEVICE_LOG_KEEP)
        self.stray_ok = 0                            # ok / error:N answering nothing sent
        self._stray_since_banner = 0                 # of those, after GRBL's (re)start: the answers are out of step
        # (sim time, line) of the last lines/realtime chars issued: a long job polls `?` every few ms
        self.sent: collections.deque = collections.deque(maxlen=20000)
        self.port_lost: str | None = None
        self._wco = None
        self._lock = threading.RLock()               # writers
        self._cv = threading.Condition()            # reader -> waiters
        self._inflight: collections.deque = collections.deque()   # [line, nbytes, result or None]
        self._banner_seen = 0
        self._status_seq = 0
        self._settings_buf: dict[int, float] = {}
        self._settings_lines = 0                     # `$n=` lines since `$$` was sent
        self._link: SerialLink | None = None

    # ---------------------------------------------------------------- connection
    def connect(self, banner_timeout_s: float = 3.0, banner_wait_s: float = 2.0) -> str:
        """Open the port, wait `banner_wait_s` for the welcome banner (an Arduino
        resets when the port opens and prints it after its boot loader), else ask
        for it with a soft reset; then read `$$` and one status report."""
        self._link = SerialLink(self.port, self.baudrate, "grbl-reader", self._handle_line, self._lost,
                                self._malformed, write_timeout_s=self.timeout_s)
        self.ser = self._link.open()
        if not self._wait(lambda: self._banner_seen > 0, banner_wait_s):
            # no banner (already running, or opened without a DTR reset): ask for one
            self._write(b"\x18", "0x18 (soft reset to get the banner)")
            if not self._wait(lambda: self._banner_seen > 0, banner_timeout_s):
                self._raise_lost()
                raise DeviceError("timeout", f"{self._name()}: no GRBL welcome banner within "
                                  f"{banner_timeout_s:g} s{self._noise() or ' (wrong port or baud rate?)'}")
        major_minor = tuple(int(x) for x in re.match(r"(\d+)\.(\d+)", self.version or "0.0").groups())
        if major_minor < (1, 1):   # 0.9's `$$` lines carry text and its errors are words, not codes
            raise DeviceError("protocol", f"{self._name()}: Grbl {self.version}: fabsim speaks GRBL 1.1's "
                              "protocol; update the controller's firmware")
        self.read_settings()
        self.query_status()
        return self.version or "?"

    def close(self) -> None:
        if self._link is not None:
            self._link.close()

    def _name(self) -> str:
        return self.port if isinstance(self.port, str) else "GRBL"

    # ------------------------------------------------------------------- reader
    def _malformed(self, raw: bytes) -> None:
        text = raw.decode("ascii", "backslashreplace")
        self._keep(self.malformed, "malformed", {"line": text})

    def _keep(self, log: BoundedLog, kind: str, data: dict) -> None:
        said = log.append(data.get("line"))
        if said == "forward":
            self.on_event(kind, data)
        elif said == "flood":
            self.on_event("flood", {"what": kind, "logged": log.keep,
                                    "note": f"more than {log.keep} {kind} lines: the rest are only counted"})

    def _noise(self) -> str:
        """', meanwhile N malformed lines' for a timeout's message, when there were any."""
        n = self.malformed.total + self.stray_ok
        return f", meanwhile {n} malformed or unasked-for lines (line noise or a wrong baud rate?)" if n else ""

    def counts(self) -> dict:
        """What the device sent unasked, for the job log's end."""
        return {"messages": self.messages.total, "malformed": self.malformed.total, "stray_ok": self.stray_ok}

    def listen(self, on_event: Callable[[str, dict], None]) -> None:
        """Send events to `on_event` from now on (a job's log), with bounds of its own."""
        self.on_event = on_event
        self.messages.new_listener()
        self.malformed.new_listener()

    def _handle_line(self, line: str, raw: bytes) -> None:
        """One printable line from the link (SerialLink): an answer, a status report, an alarm, ..."""
        with self._cv:
            if line == "ok" or line.startswith("error:"):
                if line != "ok":
                    try:
                        code = int(line[6:])
                    except ValueError:
                        self._malformed(raw)
                        return
                if not self._inflight or (line == "ok" and self._inflight[0][0] == "$$"
                                          and self._settings_lines == 0):
                    # an answer to nothing, or an ok before `$$` printed a single setting
                    self.stray_ok += 1
                    if self._banner_seen:
                        self._stray_since_banner += 1
                    self._malformed(raw)
                    return
                item = self._inflight.popleft()
                item[2] = "ok" if line == "ok" else code
                self._cv.notify_all()
            elif line.startswith("<"):
                try:
                    s = parse_status(line, self._wco)
                except ValueError as exc:
                    self._malformed(raw)
                    self.on_event("malformed_status", {"line": line, "why": str(exc)})
                    return
                self._wco = s.wco
                self.status = s
                if s.state != "Alarm":
                    pass
                self._status_seq += 1
                self._cv.notify_all()
            elif line.startswith("ALARM:"):
                try:
                    code = int(line[6:])
                except ValueError:
                    self._malformed(raw)
                    return
                self.alarm = code
                self.on_event("alarm", {"code": code, "message": alarm_message(code)})
                self._cv.notify_all()
            elif _BANNER.match(line):
                self.version = _BANNER.match(line).group(1)
                self._banner_seen += 1
                # a reset flushes GRBL's buffers: nothing in flight will be answered
                for item in self._inflight:
                    item[2] = "reset"
                self._inflight.clear()
                self.on_event("banner", {"line": line})
                self._cv.notify_all()
            elif _SETTING.match(line):
                m = _SETTING.match(line)
                self._settings_buf[int(m.group(1))] = float(m.group(2))
                self._settings_lines += 1
            elif line.startswith("[") and line.endswith("]"):
                self._keep(self.messages, "message", {"line": line})
            elif line.startswith(">") and line.endswith(":ok"):
                pass  # startup-line echo
            else:
                self._malformed(raw)

    def _lost(self, why: str) -> None:
        with self._cv:
            self.port_lost = why
            for item in self._inflight:
                item[2] = "lost"
            self._cv.notify_all()
        self.on_event("port_lost", {"why": why})

    def _raise_lost(self) -> None:
        if self.port_lost:
            raise DeviceError("port_lost", f"{self._name()}: port lost ({self.port_lost})")

    def _wait(self, pred: Callable[[], bool], timeout_s: float) -> bool:
        end = time.perf_counter() + timeout_s
        with self._cv:
            while not pred():
                if self.port_lost:
                    return False
                left = end - time.perf_counter()
                if left <= 0:
                    return False
                self._cv.wait(min(left, 0.05))
            return True

    # ------------------------------------------------------------------ writing
    def _write(self, data: bytes, label: str) -> None:
        self._raise_lost()
        with self._lock:
            try:
                self._link.write(data)
            except Exception as exc:
                self._lost(f"write failed: {' '.join(str(exc).split()) or type(exc).__name__}")
                self._raise_lost()
        self.sent.append((self.clock.now(), label))

    def realtime(self, ch: bytes, label: str) -> None:
        self._write(ch, label)

    def send(self, line: str, wait: bool = True, timeout_s: float | None = None):
        """Send one line. Character counting: blocks only while GRBL's RX buffer
        would overflow; `wait=True` then waits for this line's ok. Raises
        DeviceError('error', ...) on error:N, ('port_lost'|'timeout'|'alarm')."""
        line = line.strip()
        self.check_in_step()
        data = (line + "\n").encode("ascii")
        if len(data) > RX_BUFFER_SIZE - 1:
            raise ValueError(f"line longer than GRBL's {RX_BUFFER_SIZE}-byte buffer: {line}")
        timeout = self.timeout_s if timeout_s is None else timeout_s
        limit = RX_BUFFER_SIZE - 1 if self.streaming == "count" else 0
        room = lambda: sum(i[1] for i in self._inflight) + len(data) <= limit or not self._inflight  # noqa: E731
        if not self._wait(room, timeout):
            self._raise_lost()
            raise DeviceError("timeout", f"{self._name()}: no answer within {timeout:g} s "
                              f"(waiting for buffer room to send '{line}'){self._noise()}")
        item = [line, len(data), None]
        with self._cv:
            self._inflight.append(item)
        self._write(data, line)
        if not wait:
            return item
        return self._result(item, timeout)

    def _result(self, item, timeout_s: float):
        if not self._wait(lambda: item[2] is not None, timeout_s):
            self._raise_lost()
            raise DeviceError("timeout", f"{self._name()}: no answer to '{item[0]}' within {timeout_s:g} s"
                              f"{self._noise()}")
        r = item[2]
        if r == "ok":
            return "ok"
        if r == "lost":
            self._raise_lost()
        if r == "reset":
            raise DeviceError("reset", f"{self._name()}: the controller reset before answering '{item[0]}'")
        raise DeviceError("error", f"{self._name()}: '{item[0]}' -> {error_message(r)}")

    def stream(self, lines, timeout_s: float | None = None) -> None:
        """Stream G-code lines (character counting or send-response) and wait for every ok."""
        items = [self.send(ln, wait=False, timeout_s=timeout_s) for ln in lines]
        for it in items:
            self._result(it, self.timeout_s if timeout_s is None else timeout_s)

    # ----------------------------------------------------------------- commands
    def read_settings(self) -> dict[int, float]:
        """`$$`, send-response: nothing else in flight, so its ok ends the listing."""
        if not self._wait(lambda: not self._inflight, self.timeout_s):
            self._raise_lost()
            raise DeviceError("timeout", f"{self._name()}: earlier lines still unanswered after "
                              f"{self.timeout_s:g} s; cannot read the settings")
        with self._cv:
            self._settings_buf = {}
            self._settings_lines = 0
        self.send("$$")
        self.settings = dict(self._settings_buf)
        return self.settings

    def setting(self, n: int) -> float:
        """Setting $n as the controller reported it; DeviceError('settings') when it
        did not report it or the value is outside SETTING_RANGES."""
        what = SETTING_NAMES.get(n, "setting")
        if n not in self.settings:
            got = f"{len(self.settings)} settings" if self.settings else "no settings"
            raise DeviceError("settings", f"{self._name()}: the controller did not report ${n} ({what}) in its "
                              f"$$ listing ({got}{self._noise()}): refusing to plan with assumed limits")
        v = float(self.settings[n])
        lo, lo_ok = SETTING_RANGES.get(n, (-_FLOAT32_MAX, True))
        if not (v > lo or (lo_ok and v == lo)) or abs(v) > _FLOAT32_MAX:
            need = f"{'>=' if lo_ok else '>'} {lo:g}"
            raise DeviceError("settings", f"{self._name()}: the controller reports ${n}={v:g} ({what}); it must be "
                              f"{need}: set it on the controller (${n}=<value>) before running a job")
        return v

    def check_settings(self, numbers) -> None:
        """Raise DeviceError('settings') for the first of `numbers` missing or out
        of range, DeviceError('protocol') when the answers are out of step."""
        self.check_in_step()
        for n in numbers:
            self.setting(n)

    def check_in_step(self) -> None:
        """GRBL answers each line once, in order; an answer to nothing since it
        started means an ok can no longer be matched to its line (a second program
        on the port, or not a GRBL), so no ok can be trusted to mean a move was taken."""
        if self._stray_since_banner:
            raise DeviceError("protocol", f"{self._name()}: the controller sent {self._stray_since_banner} "
                              "'ok'/'error' answers to nothing: its answers cannot be matched to the lines sent "
                              "(another program on the port, or not a GRBL?)")

    def settings_problems(self, numbers) -> list[str]:
        """One line per setting of `numbers` that `setting(n)` would refuse."""
        out = []
        for n in dict.fromkeys(numbers):
            try:
                self.setting(n)
            except DeviceError as exc:
                out.append(str(exc))
        return out

    def query_status(self, timeout_s: float | None = None) -> GrblStatus:
        seq = self._status_seq
        self.realtime(b"?", "?")
        timeout = self.timeout_s if timeout_s is None else timeout_s
        if not self._wait(lambda: self._status_seq > seq, timeout):
            self._raise_lost()
            raise DeviceError("timeout", f"{self._name()}: no status report within {timeout:g} s{self._noise()}")
        return self.status

    def feed_hold(self) -> None:
        self.realtime(b"!", "!")

    def resume(self) -> None:
        self.realtime(b"~", "~")

    def jog_cancel(self) -> None:
        self.realtime(b"\x85", "0x85")

    def soft_reset(self, timeout_s: float | None = None) -> None:
        """0x18: GRBL aborts motion and buffers and prints its banner again."""
        n = self._banner_seen
        self.realtime(b"\x18", "0x18")
        if not self._wait(lambda: self._banner_seen > n, self.timeout_s if timeout_s is None else timeout_s):
            self._raise_lost()
            raise DeviceError("timeout", f"{self._name()}: no banner after soft reset{self._noise()}")

    def unlock(self) -> None:
        self.send("$X")
        self.alarm = None

    def home(self, timeout_s: float | None = None) -> GrblStatus:
        """$H; waits for its ok (GRBL answers when the cycle is over)."""
        if timeout_s is None:
            travel = self.setting(132)
            seek = self.setting(25) / 60.0
            # (capped: a $132 of 1e30 mm is "> 0" but no cycle takes more than an hour)
            timeout_s = self.timeout_s + min(3600.0, 3.0 * self.clock.wall(1.5 * travel / seek + 5.0))
        self.alarm = None
        self.send("$H", timeout_s=timeout_s)
        self._check_alarm("homing")
        return self.query_status()

    def jog(self, dz_mm: float, feed_mm_min: float) -> None:
        self.send(f"$J=G21 G91 Z{dz_mm:.3f} F{feed_mm_min:.1f}")

    def move_z(self, z_mm: float, feed_mm_min: float, wait: bool = True):
        """Absolute linear move `G90 G1 Z.. F..` in machine mm at feed mm/min."""
        return self.send(f"G21 G90 G1 Z{z_mm:.3f} F{feed_mm_min:.1f}", wait=wait)

    def _check_alarm(self, doing: str) -> None:
        if self.alarm is not None:
            raise DeviceError("alarm", f"{self._name()}: {alarm_message(self.alarm)} (during {doing})")

    def wait_idle(self, timeout_sim_s: float, poll_s: float | None = None, stop: threading.Event | None = None,
                  on_status: Callable[[GrblStatus], None] | None = None, doing: str = "motion") -> GrblStatus:
        """Poll `?` until Idle; raises on alarm, port loss, stop, a Hold nobody
        asked for, or after timeout_sim_s (simulated seconds) + the reply timeout."""
        end = time.perf_counter() + self.clock.wall(timeout_sim_s) + self.timeout_s
        if poll_s is None:  # a poll every 0.1 simulated s, within 2..50 ms of wall time
            poll_s = min(0.05, max(0.002, self.clock.wall(0.1)))
        while True:
            if stop is not None and stop.is_set():
                raise StopRequested(f"stop pressed during {doing}")
            s = self.query_status()
            if on_status is not None:
                on_status(s)
            self._check_alarm(doing)
            if s.state == "Alarm":
                raise DeviceError("alarm", f"{self._name()}: controller in Alarm state during {doing}")
            if s.state == "Idle" and not self._inflight:
                return s
            if s.state in ("Door",):
                raise DeviceError("door", f"{self._name()}: safety door opened during {doing}")
            if time.perf_counter() > end:
                raise DeviceError("timeout", f"{self._name()}: {doing} not finished within "
                                  f"{timeout_sim_s:.1f} s (state {s.state}, Z {s.z})")
            time.sleep(poll_s)

    def stop_motion(self, settle_s: float = 0.5) -> list[str]:
        """Safe stop: feed hold (decelerate without losing position), wait for
        Hold:0 briefly, then soft reset (flush every queued move). Never raises;
        returns what it did, for the log."""
        did = []
        try:
            self.feed_hold()
            did.append("feed hold")
            end = time.perf_counter() + settle_s
            while time.perf_counter() < end:
                try:
                    s = self.query_status(timeout_s=min(0.3, self.timeout_s))
                except DeviceError:
                    break
                if s.state in ("Idle", "Alarm") or (s.state == "Hold" and s.substate == 0):
                    break
                time.sleep(0.02)
        except DeviceError as exc:
            did.append(f"feed hold failed: {exc}")
        try:
            self.soft_reset(timeout_s=min(1.0, self.timeout_s))
            did.append("soft reset")
        except DeviceError as exc:
            did.append(f"soft reset failed: {exc}")
        return did
