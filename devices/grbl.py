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
LINE_BUFFER_SIZE = 80      # protocol.h: a line keeps 79 characters after blanks and comments go
ALARM_PAUSE_S = 0.5        # report.c: GRBL's main loop waits this long after printing ALARM:N
CRITICAL_ALARMS = (1, 2)   # protocol.c: after these GRBL answers nothing, not even `?`, until 0x18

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

# What to do after each alarm (GRBL 1.1 interface.md, alarm_codes_en_US.csv)
ALARM_ADVICE = {
    1: "check the limit switch and what hit it, soft-reset, then re-home ($H): the position is lost",
    2: "the target is outside the travel ($130-$132): soft-reset, then unlock ($X, the position is kept) "
       "or re-home",
    3: "re-home ($H): the reset stopped the motion abruptly and the position is lost",
    4: "check the probe's wiring", 5: "check the probe's wiring and the travel",
    6: "re-home ($H)", 7: "close the door, then re-home ($H)",
    8: "check the limit switch's wiring, or increase the pull-off $27, then re-home",
    9: "check the limit switch's wiring and $130-$132 (search distance), then re-home",
    10: "check the second limit switch's wiring, then re-home",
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
_STARTUP = re.compile(r"^\$N(\d)=(.*)$")          # `$N` listing: the stored startup lines
_STARTUP_RUN = re.compile(r"^>(.*):(ok|error:\d+)$")  # a startup line run after boot, and its answer
_NUM = r"-?\d+(?:\.\d*)?"


def error_message(code: int) -> str:
    short, desc = ERROR_CODES.get(code, ("Unknown error", "not in the GRBL 1.1 error table"))
    return f"error:{code} {short}: {desc}"


def alarm_message(code: int) -> str:
    short, desc = ALARM_CODES.get(code, ("Unknown alarm", "not in the GRBL 1.1 alarm table"))
    return f"ALARM:{code} {short}: {desc}"


def alarm_advice(code: int) -> str:
    """What the operator does next after ALARM:code."""
    return ALARM_ADVICE.get(code, "soft-reset, check the machine, then re-home ($H)")


def grbl_line(text: str) -> str:
    """`text` as GRBL's protocol loop keeps it (protocol.c): blanks, control
    characters, `/`, `(...)` and `;...` comments dropped, letters upper-cased.
    More than LINE_BUFFER_SIZE - 1 characters of it overflow GRBL's buffer (error:11)."""
    out, paren, semi = [], False, False
    for c in text:
        if paren:
            paren = c != ")"
        elif semi or c <= " " or c == "/":
            continue
        elif c == "(":
            paren = True
        elif c == ";":
            semi = True
        else:
            out.append(c.upper())
    return "".join(out)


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


def move_line(z_mm: float, feed_mm_min: float) -> str:
    """The line of a linear move to machine Z z_mm at feed_mm_min (G53: machine coordinates)."""
    return f"G21 G90 G53 G1 Z{z_mm:.3f} F{feed_mm_min:.1f}"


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
        self.locked = False              # ALARM:1/2 seen, no banner since: GRBL answers nothing until 0x18
        self._reset_to_continue = False  # and it said so: a reset now is taken
        self._alarm_seq = 0
        self._errors = 0                 # error:N answers so far
        self.startup_lines: dict[int, str] = {}   # `$N` listing
        self.connect_log: list[tuple[str, dict]] = []   # banner and messages before a job listened
        self._listened = False

    # ---------------------------------------------------------------- connection
    def connect(self, banner_timeout_s: float = 3.0, banner_wait_s: float = 2.0) -> str:
        """Open the port, wait `banner_wait_s` for the welcome banner (an Arduino
        resets when the port opens and prints it after its boot loader), else ask
        for it with a soft reset; then read `$$` and one status report."""
        self._link = SerialLink(self.port, self.baudrate, "grbl-reader", self._handle_line, self._lost,
                                self._malformed, write_timeout_s=self.timeout_s)
        self.ser = self._link.open()
        if not self._wait(lambda: self._banner_seen > 0, banner_wait_s):
            # no banner (already running, or opened without a DTR reset): a reset would
            # abort a motion in progress, so ask for the state first
            self._reset_if_safe()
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

    def _reset_if_safe(self) -> None:
        """Soft-reset for the banner unless a status report shows motion (Run, Jog,
        Home, Hold): then refuse (DeviceError 'busy'). No report: GRBL may be
        locked by a limit alarm, which only a reset ends; nothing moves then."""
        seq = self._status_seq
        self._write(b"?", "? (before resetting for the banner)")
        if self._wait(lambda: self._status_seq > seq, self.timeout_s) and self.status.state in (
                "Run", "Jog", "Home", "Hold"):
            raise DeviceError("busy", f"{self._name()}: the controller is already running (state "
                              f"{self.status.state}, Z {self.status.z}) and printed no banner; fabsim would have "
                              "to reset it to start, which aborts that motion: let it finish or stop it, then connect again")
        why = (f"state {self.status.state}" if self._status_seq > seq else "no status report")
        self._emit("reset_on_connect", {"why": f"no banner when the port opened ({why}): soft reset to read it"})
        self._write(b"\x18", "0x18 (soft reset to get the banner)")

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
            self._emit(kind, data)
        elif said == "flood":
            self._emit("flood", {"what": kind, "logged": log.keep,
                                    "note": f"more than {log.keep} {kind} lines: the rest are only counted"})

    def _noise(self) -> str:
        """', meanwhile N malformed lines' for a timeout's message, when there were any."""
        n = self.malformed.total + self.stray_ok
        return f", meanwhile {n} malformed or unasked-for lines (line noise or a wrong baud rate?)" if n else ""

    def counts(self) -> dict:
        """What the device sent unasked, for the job log's end."""
        return {"messages": self.messages.total, "malformed": self.malformed.total, "stray_ok": self.stray_ok}

    def listen(self, on_event: Callable[[str, dict], None]) -> None:
        """Send events to `on_event` from now on (a job's log), with bounds of its own;
        it first gets what the controller said while connecting (banner, messages)."""
        with self._cv:  # the reader thread must not add to the connect log while it is replayed
            self.on_event = on_event
            replay = list(self.connect_log) if not self._listened else []
            # the replayed lines count towards the job log's own bound on each kind
            self.messages.new_listener(sum(kind == "message" for kind, _ in replay))
            self.malformed.new_listener(sum(kind == "malformed" for kind, _ in replay))
            for kind, data in replay:
                on_event(kind, {**data, "during": "connect"})
            self._listened = True

    def _emit(self, kind: str, data: dict) -> None:
        if not self._listened and len(self.connect_log) < DEVICE_LOG_KEEP:
            self.connect_log.append((kind, data))
        self.on_event(kind, data)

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
                self._errors += line != "ok"
                self._cv.notify_all()
            elif line.startswith("<"):
                try:
                    s = parse_status(line, self._wco)
                except ValueError as exc:
                    self._malformed(raw)
                    self._emit("malformed_status", {"line": line, "why": str(exc)})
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
                self._alarm_seq += 1
                self.locked = self.locked or code in CRITICAL_ALARMS
                self._emit("alarm", {"code": code, "message": alarm_message(code), "advice": alarm_advice(code)})
                self._cv.notify_all()
            elif _BANNER.match(line):
                self.version = _BANNER.match(line).group(1)
                self._banner_seen += 1
                self.locked = self._reset_to_continue = False
                # a reset flushes GRBL's buffers: nothing in flight will be answered
                for item in self._inflight:
                    item[2] = "reset"
                self._inflight.clear()
                self._emit("banner", {"line": line})
                self._cv.notify_all()
            elif _SETTING.match(line):
                m = _SETTING.match(line)
                self._settings_buf[int(m.group(1))] = float(m.group(2))
                self._settings_lines += 1
            elif _STARTUP.match(line):
                m = _STARTUP.match(line)
                self.startup_lines[int(m.group(1))] = m.group(2)
            elif line.startswith("[") and line.endswith("]"):
                if line == "[MSG:Reset to continue]":
                    self._reset_to_continue = True
                    self._cv.notify_all()
                self._keep(self.messages, "message", {"line": line})
            elif _STARTUP_RUN.match(line):
                m = _STARTUP_RUN.match(line)
                self._emit("startup_line", {"line": m.group(1), "answer": m.group(2)})
            else:
                self._malformed(raw)

    def _lost(self, why: str) -> None:
        with self._cv:
            self.port_lost = why
            for item in self._inflight:
                item[2] = "lost"
            self._cv.notify_all()
        self._emit("port_lost", {"why": why})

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
        self._raise_locked()
        data = (line + "\n").encode("ascii")
        kept = len(grbl_line(line))
        if kept > LINE_BUFFER_SIZE - 1 or len(data) > RX_BUFFER_SIZE - 1:
            raise ValueError(f"line of {kept} characters (without blanks and comments): GRBL's line buffer holds "
                             f"{LINE_BUFFER_SIZE - 1} (it would answer error:11): {line}")
        timeout = self.timeout_s if timeout_s is None else timeout_s
        limit = RX_BUFFER_SIZE - 1 if self.streaming == "count" else 0
        errors = self._errors
        room = lambda: (sum(i[1] for i in self._inflight) + len(data) <= limit or not self._inflight  # noqa: E731
                        or self.locked or self._errors > errors)
        if not self._wait(room, timeout):
            self._raise_lost()
            self._raise_locked()
            raise DeviceError("timeout", f"{self._name()}: no answer within {timeout:g} s "
                              f"(waiting for buffer room to send '{line}'){self._noise()}")
        item = [line, len(data), None]
        self._raise_locked()
        with self._cv:
            self._inflight.append(item)
        self._write(data, line)
        if not wait:
            return item
        return self._result(item, timeout)

    def _result(self, item, timeout_s: float):
        if not self._wait(lambda: item[2] is not None or self.locked, timeout_s):
            self._raise_lost()
            self._raise_locked()
            raise DeviceError("timeout", f"{self._name()}: no answer to '{item[0]}' within {timeout_s:g} s"
                              f"{self._noise()}")
        r = item[2]
        if r is None:
            self._raise_locked()
        if r == "ok":
            return "ok"
        if r == "lost":
            self._raise_lost()
        if r == "reset":
            raise DeviceError("reset", f"{self._name()}: the controller reset before answering '{item[0]}'")
        raise DeviceError("error", f"{self._name()}: '{item[0]}' -> {error_message(r)}")

    def stream(self, lines, timeout_s: float | None = None) -> None:
        """Stream G-code lines (character counting or send-response) and wait for
        every ok. On the first error:N nothing more is sent and a feed hold stops
        what GRBL already took; DeviceError('error') names that line (1-based)."""
        lines = list(lines)
        timeout = self.timeout_s if timeout_s is None else timeout_s
        items = []
        for ln in lines:
            if self._first_error(items) is not None:
                break
            items.append(self.send(ln, wait=False, timeout_s=timeout))
        for it in items:
            if self._first_error(items) is not None:
                break
            try:
                self._result(it, timeout)
            except DeviceError as exc:
                if exc.kind != "error":
                    raise
        i = self._first_error(items)
        if i is not None:
            self.feed_hold()
            raise DeviceError("error", f"{self._name()}: line {i + 1} of {len(lines)} '{items[i][0]}' -> "
                              f"{error_message(items[i][2])}; stopped sending ({len(lines) - len(items)} lines "
                              f"not sent) and held the motion (feed hold: resume with ~ or reset)")

    @staticmethod
    def _first_error(items) -> int | None:
        return next((i for i, it in enumerate(items) if isinstance(it[2], int)), None)

    def _raise_locked(self) -> None:
        """After ALARM:1/2 GRBL answers nothing until a soft reset: say so now, not as a timeout."""
        if self.locked:
            raise DeviceError("alarm", self.alarm_text())

    def alarm_text(self) -> str:
        """The current alarm: code, meaning, what to do (and a closed switch, if the last report showed one)."""
        if self.alarm is None:
            return f"{self._name()}: controller in Alarm state: unlock ($X) or re-home ($H)"
        pins = self.status.pins if self.status is not None else ""
        switch = f"; the last status showed the {', '.join(pins)} limit switch closed" if pins else ""
        lock = "; GRBL answers nothing until a soft reset" if self.locked else ""
        return f"{self._name()}: {alarm_message(self.alarm)}{lock}; {alarm_advice(self.alarm)}{switch}"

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
        """`?` and its report; DeviceError('alarm') at once while GRBL is locked by ALARM:1/2."""
        self._raise_locked()
        seq = self._status_seq
        self.realtime(b"?", "?")
        timeout = self.timeout_s if timeout_s is None else timeout_s
        # (GRBL holds a report back for the pause after an alarm line)
        if not self._wait(lambda: self._status_seq > seq or self.locked,
                          timeout + self.clock.wall(ALARM_PAUSE_S)):
            self._raise_lost()
            self._raise_locked()
            raise DeviceError("timeout", f"{self._name()}: no status report within {timeout:g} s{self._noise()}")
        if self._status_seq == seq:
            self._raise_locked()
        return self.status

    def feed_hold(self) -> None:
        self.realtime(b"!", "!")

    def resume(self) -> None:
        self.realtime(b"~", "~")

    def jog_cancel(self) -> None:
        self.realtime(b"\x85", "0x85")

    def soft_reset(self, timeout_s: float | None = None) -> int | None:
        """0x18: GRBL aborts motion and buffers and prints its banner again.
        After ALARM:1/2 it first waits for `[MSG:Reset to continue]` (a reset
        during the alarm's pause is discarded). Waits for the banner `timeout_s`
        plus GRBL's pause after an alarm line. Returns the code of an alarm the
        reset raised (3: it interrupted motion, the position is lost), else None."""
        timeout = (self.timeout_s if timeout_s is None else timeout_s) + self.clock.wall(ALARM_PAUSE_S)
        if self.locked and not self._wait(lambda: self._reset_to_continue, timeout):
            self._raise_lost()
            raise DeviceError("timeout", f"{self._name()}: no [MSG:Reset to continue] after {alarm_message(self.alarm)}")
        n, seq = self._banner_seen, self._alarm_seq
        self.realtime(b"\x18", "0x18")
        if not self._wait(lambda: self._banner_seen > n, timeout + self.clock.wall(ALARM_PAUSE_S)):
            self._raise_lost()
            raise DeviceError("timeout", f"{self._name()}: no banner after soft reset{self._noise()}")
        return self.alarm if self._alarm_seq > seq else None

    def unlock(self) -> None:
        """$X; after ALARM:1/2 a soft reset first (GRBL takes nothing else then)."""
        if self.locked:
            self.soft_reset()
        self.send("$X")
        self.alarm = None

    def home(self, timeout_s: float | None = None) -> GrblStatus:
        """$H; waits for its ok (GRBL answers when the cycle is over). After
        ALARM:1/2 a soft reset first: GRBL takes nothing else then."""
        if timeout_s is None:
            travel = self.setting(132)
            seek = self.setting(25) / 60.0
            # (capped: a $132 of 1e30 mm is "> 0" but no cycle takes more than an hour)
            timeout_s = self.timeout_s + min(3600.0, 3.0 * self.clock.wall(1.5 * travel / seek + 5.0))
        if self.locked:
            self.soft_reset()
        self.alarm = None
        self.send("$H", timeout_s=timeout_s)
        self._check_alarm("homing")
        return self.query_status()

    def jog(self, dz_mm: float, feed_mm_min: float) -> None:
        """Relative jog (G91: the same in machine and work coordinates)."""
        self.send(f"$J=G21 G91 Z{dz_mm:.3f} F{feed_mm_min:.1f}")

    def move_z(self, z_mm: float, feed_mm_min: float, wait: bool = True):
        """Linear move to machine Z (mm, the frame `.z` reports) at feed mm/min:
        G53, so a work offset (G92, G54) does not shift it."""
        return self.send(move_line(z_mm, feed_mm_min), wait=wait)

    def _check_alarm(self, doing: str) -> None:
        if self.alarm is not None:
            raise DeviceError("alarm", f"{self.alarm_text()} (during {doing})")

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
                raise DeviceError("alarm", f"{self.alarm_text()} (during {doing})")
            if s.state == "Idle" and not self._inflight:
                return s
            if s.state in ("Door",):
                raise DeviceError("door", f"{self._name()}: safety door opened during {doing}")
            if time.perf_counter() > end:
                raise DeviceError("timeout", f"{self._name()}: {doing} not finished within "
                                  f"{timeout_sim_s:.1f} s (state {s.state}, Z {s.z})")
            time.sleep(poll_s)

    def stop_motion(self) -> list[str]:
        """Safe stop: feed hold (decelerate along the path, position kept), wait
        by status for Hold:0 (or Idle) as long as braking from the current feed
        at $122 takes, then soft reset (flush the planner): a reset after a
        completed hold raises no ALARM:3. Locked by ALARM:1/2, only the reset
        (GRBL takes nothing else). Never raises; returns what it did, for the log."""
        did = []
        if not self.locked:
            did += self._hold_and_wait()
        try:
            code = self.soft_reset()
            did.append("soft reset confirmed (banner)" + (f"; it raised {alarm_message(code)}; {alarm_advice(code)}"
                                                         if code is not None else ""))
        except DeviceError as exc:
            did.append(f"soft reset failed: {exc}")
        return did

    def _hold_and_wait(self) -> list[str]:
        try:
            self.feed_hold()
            s = self.status
            feed = s.feed_mm_min if s is not None and s.feed_mm_min is not None else self.settings.get(112, 0.0)
            accel = self.settings.get(122, 0.0)
            brake_s = (feed / 60.0) / accel if accel > 0 else 10.0
            end = time.perf_counter() + self.clock.wall(1.5 * brake_s + 0.2) + self.timeout_s
            while True:
                s = self.query_status()
                if s.state in ("Idle", "Alarm") or (s.state == "Hold" and s.substate == 0):
                    return [f"feed hold ({s.state}{':0' if s.state == 'Hold' else ''} at Z {s.z})"]
                if time.perf_counter() > end:
                    return [f"feed hold not confirmed within {1.5 * brake_s + 0.2:.1f} s (state {s.state}, Z {s.z}): "
                            "resetting anyway, the position may be lost"]
                time.sleep(min(0.02, max(0.002, self.clock.wall(0.05))))
        except DeviceError as exc:
            return [f"feed hold failed: {exc}"]
