"""A GRBL 1.1 controller emulator behind a real pseudo-terminal.

`GrblEmulator(clock=SimClock(50)).start()` opens a pty pair (os.openpty, raw
mode), runs the firmware loop in a thread and exposes `port` (the slave's path,
e.g. /dev/pts/7) for `GrblStage(port)` or any GRBL sender. It implements the
parts of GRBL 1.1 fabsim uses, with the same bytes on the wire: banner,
`$$`/`$N=V`, `$X`, `$H`, `$J=`, G0/G1/G4 with G20/G21/G90/G91, the real-time
characters `?` `!` `~` 0x18 0x85, status reports, ok / error:N / ALARM:N, a
15-block planner and the 128-byte RX buffer (an overflow is recorded, as it
would corrupt a real GRBL's input).

Motion is simulated on the shared clock: each block accelerates at $122 to
min(F, $112) and decelerates to a stop at its end (no junction blending: one
axis, so the profile of a single long move is exact); feed hold decelerates at
$122 (Hold:1, then Hold:0), resume continues the block, a soft reset while
moving (or while a hold still decelerates) stops at once and raises ALARM:3
(position lost), after a completed hold it does not. Homing ($22=1) seeks up at
$25, sets MPos Z = -$27; soft limits ($20=1) keep Z in [-$132, 0]; a hard limit
switch sits at `limit_low_mm`. As GRBL 1.1h (devices/PROTOCOL.md §1 lists each
behaviour with its source): after any ALARM line nothing for ALARM_PAUSE_S;
after ALARM:1/2 `[MSG:Reset to continue]` and nothing at all, not even `?`,
until 0x18; error:11 beyond 79 kept characters; G53 and G92; `$N` startup lines;
negative settings refused, $25=0 / $122=0 accepted (the motion never
progresses). Defaults: GRBL's generic rates and accelerations.

Faults for tests (`vanish`, `hang`, `inject`, `malformed_every`,
`trigger_limit`, and `flood` from PtyEmulator: `[MSG:]` lines, stray `ok`s, an
endless line): see each method; `settings={122: 0}` reports that value (GRBL
itself accepts it), `{122: None}` leaves $122 out of `$$`. `history` keeps every motion segment so
`z_at(t)` gives the simulated position at any past time.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass

from fabsim.devices.common import PtyEmulator, SimClock
from fabsim.devices.grbl import ALARM_PAUSE_S, CRITICAL_ALARMS, grbl_line, LINE_BUFFER_SIZE

# GRBL 1.1h's generic defaults (defaults.h) for rates and accelerations; homing,
# hard and soft limits on, and 400 mm of Z travel, as on the dipping machine
DEFAULT_SETTINGS = {
    0: 10, 1: 25, 2: 0, 3: 0, 4: 0, 5: 0, 6: 0, 10: 1, 11: 0.010, 12: 0.002, 13: 0, 20: 1, 21: 1, 22: 1,
    23: 0, 24: 25.0, 25: 500.0, 26: 250, 27: 1.0, 30: 1000, 31: 0, 32: 0,
    100: 800.0, 101: 800.0, 102: 800.0, 110: 500.0, 111: 500.0, 112: 500.0,
    120: 10.0, 121: 10.0, 122: 10.0, 130: 200.0, 131: 200.0, 132: 400.0,
}
PLANNER_BLOCKS = 15
RX_BUFFER = 128
STARTUP_LINES = 2         # config.h N_STARTUP_LINE
def banner(version: str = "1.1h") -> bytes:
    return b"\r\nGrbl " + version.encode("ascii") + b" ['$' for help]\r\n"


@dataclass
class Segment:
    """Motion from rest at z0 (time t0) towards z1 at cruise v (mm/s), accel a; or,
    with v0 > 0, a deceleration from speed v0 to rest (feed hold)."""
    t0: float
    z0: float
    z1: float
    v: float
    a: float
    v0: float = 0.0
    kind: str = "G1"
    t_end: float = math.inf   # cut short (reset, limit, hold)

    def __post_init__(self):
        L = abs(self.z1 - self.z0)
        self.sgn = 1.0 if self.z1 >= self.z0 else -1.0
        if self.a <= 0 or (self.v <= 0 and self.v0 <= 0):   # $122=0 (GRBL accepts it): the planner never speeds up
            self.ta, self.tc, self.vp, self.duration, self.v0 = 0.0, 0.0, 0.0, math.inf, 0.0
            return
        if self.v0 > 0:          # deceleration only
            self.ta, self.tc, self.vp = 0.0, 0.0, self.v0
            self.duration = self.v0 / self.a
            return
        vp = min(self.v, math.sqrt(self.a * L))
        self.vp = vp
        self.ta = vp / self.a if vp > 0 else 0.0
        da = 0.5 * vp * self.ta
        self.tc = (L - 2 * da) / vp if vp > 0 else 0.0
        self.duration = 2 * self.ta + self.tc

    def state(self, t: float) -> tuple[float, float]:
        """(z, speed) at time t."""
        t = min(t, self.t_end) - self.t0
        if t <= 0:
            return self.z0, (self.v0 if self.v0 > 0 else 0.0)
        if self.v0 > 0:
            tt = min(t, self.duration)
            d = self.v0 * tt - 0.5 * self.a * tt * tt
            return self.z0 + self.sgn * d, max(0.0, self.v0 - self.a * tt)
        a, ta, tc, vp = self.a, self.ta, self.tc, self.vp
        if vp <= 0:
            return self.z0, 0.0
        if t < ta:
            d, v = 0.5 * a * t * t, a * t
        elif t < ta + tc:
            d, v = 0.5 * vp * ta + vp * (t - ta), vp
        elif t < self.duration:
            td = t - ta - tc
            d, v = 0.5 * vp * ta + vp * tc + vp * td - 0.5 * a * td * td, vp - a * td
        else:
            return self.z1, 0.0
        return self.z0 + self.sgn * d, v

    def done(self, t: float) -> bool:
        return t >= self.t0 + self.duration or t >= self.t_end


class GrblEmulator(PtyEmulator):
    THREAD_NAME = "grbl-emulator"
    POLL_S = 0.002
    MALFORMED = b"<Run|MPos:0.00\r\n\xff\xfegarbage\r\nokk\r\n"
    def __init__(self, clock: SimClock | None = None, settings: dict | None = None, z0_mm: float = -50.0,
                 limit_low_mm: float | None = None, homing_s: float = 2.0, version: str = "1.1h"):
        self.clock = clock or SimClock(1.0)
        self.settings = dict(DEFAULT_SETTINGS)
        self.settings.update(settings or {})
        self.z = float(z0_mm)            # machine Z, mm
        self.limit_low_mm = limit_low_mm if limit_low_mm is not None else -float(self.settings[132]) - 2.0
        self.homing_s = homing_s         # fixed part of a homing cycle (locate, debounce), sim s
        self.banner = banner(version)    # (another version: a host must refuse what it does not speak)
        self.state = "Alarm" if self.settings[22] else "Idle"
        self.substate: int | None = None
        self.alarm: int | None = None
        self.seg: Segment | None = None
        self.planner: list[tuple] = []   # queued ('move', z1, v, kind) / ('dwell', s)
        self.hold = False
        self.history: list[Segment] = []
        self.events: list[tuple[float, str]] = []   # (sim t, what) for tests
        self.received: list[tuple[float, str]] = []  # every line and real-time byte received
        self.rx_overflow = 0
        self.powered = True
        self._init_wire()
        self.realtime_when_hung = True
        self._rxbuf = b""
        self._modal_abs = True
        self._mm = True
        self._feed: float | None = None
        self._homing_until: float | None = None
        self._dwell_until: float | None = None
        self._pending_ok_after_home = False
        self._pending_ok_after_dwell = False
        self._status_n = 0
        self.critical = False            # locked after ALARM:1/2: deaf to all but 0x18
        self._soft_limit_after_hold = False   # a soft-limit target while moving: ALARM:2 once stopped
        self.limit_pressed = False       # a switch held closed (trigger_limit), shown as Pn:Z
        self.wco = 0.0                   # G92 work offset on Z, mm (cleared by a reset, as gc_init does)
        self.startup = [""] * STARTUP_LINES   # $N0, $N1: run after boot and after homing
        self._pause_until: float | None = None   # the 500 ms after an ALARM line
        self._after_pause = None
        self._status_pending = False
        self._capture: list | None = None
        self._wco_shown: float | None = None

    # ---------------------------------------------------------------- lifecycle
    def _on_start(self) -> None:
        self._boot()

    # ------------------------------------------------------------------ faults
    def vanish(self, keep_power: bool = False) -> None:
        """The USB cable is pulled: the pty closes (the host's reads fail). With
        keep_power=False the board loses power with it (a USB-powered Arduino):
        the steppers stop where they are. keep_power=True: an externally powered
        board keeps executing its planner, and nobody can stop it over serial."""
        with self._lock:
            t = self.clock.now()
            if not keep_power:
                self._cut(t)
                self.planner.clear()
                self.powered = False
                self.state = "Off"
            self.events.append((t, "vanish" + (" (power kept)" if keep_power else "")))
            self._close()

    def hang(self, realtime: bool = True) -> None:
        """The firmware's main loop stops answering (no ok, no status). With
        realtime=True the serial interrupt still acts on `!` and 0x18, as GRBL's
        real-time commands are handled in the RX ISR; motion continues."""
        with self._lock:
            self.answering = False
            self.realtime_when_hung = realtime
            self.events.append((self.clock.now(), "hang"))

    def trigger_limit(self, pressed: bool = True) -> None:
        """A hard limit switch closes: with $21=1 and not already in Alarm, an
        immediate stop and ALARM:1 (limits.c). `pressed`: it stays closed (Pn:Z)
        until release_limit()."""
        with self._lock:
            self.limit_pressed = pressed
            if self.settings[21] and self.state != "Alarm":
                self._alarm(1, self.clock.now())

    def release_limit(self) -> None:
        with self._lock:
            self.limit_pressed = False

    # ---------------------------------------------------------------- queries
    def z_at(self, t: float) -> float:
        """Simulated machine Z at sim time t (from the motion history)."""
        with self._lock:
            z = None
            for s in self.history:
                if s.t0 <= t:
                    z = s.state(t)[0]
                else:
                    break
            return self._z_before_history if z is None else z

    def moving(self) -> bool:
        with self._lock:
            t = self.clock.now()
            return self.seg is not None and not self.seg.done(t) and self.seg.state(t)[1] > 0 or bool(
                self.planner and self.powered and not self.hold and self.state not in ("Alarm", "Off"))

    # ------------------------------------------------------------------ output
    def _boot(self, t: float | None = None) -> None:
        t = self.clock.now() if t is None else t
        self.events.append((t, "boot"))
        self._out(self.banner)
        if self.state == "Alarm":
            self._line("[MSG:'$H'|'$X' to unlock]")
        else:
            self._run_startup(t)

    def _run_startup(self, t: float) -> None:
        """Each stored startup line, echoed as `>line:ok` or `>line:error:N` (report.c)."""
        for text in self.startup:
            if not text:
                continue
            out: list[str] = []
            self._capture = out
            try:
                self._execute(text, t)
            finally:
                self._capture = None
            self._line(f">{text}:{out[-1] if out else 'ok'}")

    def _line(self, text: str) -> None:
        if self._capture is not None:   # a startup line's answer goes into its echo
            self._capture.append(text)
            return
        super()._line(text)

    # ------------------------------------------------------------------ motion
    def _cut(self, t: float) -> None:
        """Stop dead at time t (reset, hard limit, power loss)."""
        if self.seg is not None:
            self.z = self.seg.state(t)[0]
            self.seg.t_end = t
            self.seg = None
        self._homing_until = None

    def _alarm(self, code: int, t: float) -> None:
        self._cut(t)
        self.planner.clear()
        self.hold = False
        self.alarm = code
        self.state = "Alarm"
        self.events.append((t, f"ALARM:{code}"))
        self._line(f"ALARM:{code}")
        self._pause(t, self._lock_critical if code in CRITICAL_ALARMS else None)

    def _pause(self, t: float, then) -> None:
        """GRBL's main loop stops for ALARM_PAUSE_S after an alarm line; `then(t)` runs after."""
        self._pause_until = t + ALARM_PAUSE_S
        self._after_pause = then

    def _lock_critical(self, t: float) -> None:
        self.critical = True
        self.events.append((t, "critical"))
        self._line("[MSG:Reset to continue]")

    def _end_pause(self, t: float) -> None:
        if self._pause_until is None or t < self._pause_until:
            return
        then, self._pause_until, self._after_pause = self._after_pause, None, None
        if then is not None:
            then(t)
        if self._status_pending and not self.critical:
            self._status(t)
        self._status_pending = False

    def _start_segment(self, t: float, z1: float, v: float, kind: str) -> None:
        a = float(self.settings[122])
        self.seg = Segment(t, self.z, z1, v, a, kind=kind)
        self.history.append(self.seg)
        self.state = "Jog" if kind == "jog" else "Run"

    @property
    def _z_before_history(self) -> float:
        return self.history[0].z0 if self.history else self.z

    def _update(self, t: float) -> None:
        if not self.powered:
            return
        if self._homing_until is not None:
            if t >= self._homing_until:
                self._homing_until = None
                self.z = -float(self.settings[27])
                self.history.append(Segment(t, self.z, self.z, 1.0, 1.0, kind="home"))
                self.state = "Idle"
                self.alarm = None
                self.events.append((t, "homed"))
                if self._pending_ok_after_home:
                    self._pending_ok_after_home = False
                    self._line("ok")
                self._run_startup(t)
            return
        if self.seg is not None:
            z, v = self.seg.state(t)
            if self.settings[21] and z < self.limit_low_mm:
                self.seg.t_end = t
                self.seg = None
                self.z = z
                self._alarm(1, t)
                return
            if self.seg.done(t):
                self.z = self.seg.z1 if self.seg.v0 == 0 and self.seg.t_end == math.inf else z
                was_hold = self.seg.kind == "hold"
                self.seg = None
                if was_hold and self._soft_limit_after_hold:
                    self._soft_limit_after_hold = False
                    self._alarm(2, t)
                    return
                if was_hold:
                    self.substate = 0
                    if self.state == "Jog":
                        self.state = "Idle"
                    return
            else:
                return
        if self.hold:
            return
        if self._dwell_until is not None:
            if t < self._dwell_until:
                return
            self._dwell_until = None
        while self.planner:
            item = self.planner.pop(0)
            if item[0] == "move":
                if abs(item[1] - self.z) < 1e-9:
                    continue
                self._start_segment(t, item[1], item[2], item[3])
                return
            if item[0] == "dwell":
                self._dwell_until = t + item[1]
                return
        if self.state in ("Run", "Jog"):
            self.state = "Idle"

    def _begin_hold(self, t: float) -> None:
        if self.state == "Jog":       # feed hold during a jog cancels it (GRBL 1.1)
            self.planner = [p for p in self.planner if p[0] != "move" or p[3] != "jog"]
        if self.seg is not None and self.seg.v0 == 0 and not self.seg.done(t):
            z, v = self.seg.state(t)
            rest = self.seg.z1
            kind = self.seg.kind
            self.seg.t_end = t
            self.z = z
            if v > 0:
                hs = Segment(t, z, z + self.seg.sgn, 0.0, float(self.settings[122]), v0=v, kind="hold")
                self.seg = hs
                self.history.append(hs)
                self.substate = 1
            else:
                self.seg = None
                self.substate = 0
            if kind != "jog":        # the rest of the block stays queued
                self.planner.insert(0, ("move", rest, self._feed_of(rest), kind))
        else:
            self.substate = 0
        if self.state == "Jog":
            self.state = "Idle" if self.seg is None else "Jog"
            self.hold = False
            return
        if self.state in ("Run", "Idle") and (self.seg is not None or self.planner):
            self.state = "Hold"
            self.hold = True

    def _feed_of(self, z1: float) -> float:
        return self._last_v

    _last_v = 1.0

    # -------------------------------------------------------------- real-time
    def _realtime(self, b: int, t: float) -> bool:
        if b == 0x3F:  # ?
            self.received.append((t, "?"))
            if self._pause_until is not None:
                self._status_pending = True    # answered after the pause, unless it ends locked
            elif self.answering and not self.critical:
                self._status(t)
            return True
        if b == 0x21:  # !
            self.received.append((t, "!"))
            if self.answering or self.realtime_when_hung:
                if self.state in ("Run", "Jog"):
                    self._begin_hold(t)
            return True
        if b == 0x7E:  # ~
            self.received.append((t, "~"))
            if self.answering and self.state == "Hold" and self.substate == 0:
                self.hold = False
                self.substate = None
                self.state = "Run" if self.planner else "Idle"
            return True
        if b == 0x18:
            self.received.append((t, "0x18"))
            if self._pause_until is not None:
                # a reset during a limit alarm's pause is cleared before the lock (protocol.c);
                # otherwise it takes effect when the pause ends
                if self._after_pause != self._lock_critical:
                    self._after_pause = self._reboot
                return True
            if self.answering or self.realtime_when_hung:
                self._reset(t)
            return True
        if b == 0x85:
            self.received.append((t, "0x85"))
            if self.state == "Jog":
                self._begin_hold(t)
            return True
        return False

    def _reset(self, t: float) -> None:
        moving = self._homing_until is not None or (self.seg is not None and self.seg.state(t)[1] > 0)
        homing = self._homing_until is not None
        self._cut(t)
        self.planner.clear()
        self.hold = False
        self.substate = None
        self._dwell_until = None
        self._pending_ok_after_home = False
        self._rxbuf = b""
        self.events.append((t, "reset" + (" while moving" if moving else "")))
        self.answering = True     # a reset revives a hung main loop
        self.critical = self._soft_limit_after_hold = False
        if moving:
            self.alarm = 6 if homing else 3
            self.state = "Alarm"
            self.events.append((t, f"ALARM:{self.alarm}"))
            self._line(f"ALARM:{self.alarm}")
            self._pause(t, self._reboot)
            return
        self._reboot(t)

    def _reboot(self, t: float) -> None:
        """main.c's re-initialisation: buffers and the parser's modal state
        (G92 included) cleared, the banner, then the unlock message or the startup lines."""
        self._rxbuf = b""
        self._modal_abs, self._mm, self._feed, self.wco = True, True, None, 0.0
        if self.state != "Alarm":
            self.state = "Idle"
        self._boot(t)

    def _status(self, t: float) -> None:
        z, v = (self.seg.state(t) if self.seg is not None else (self.z, 0.0))
        self._status_n += 1
        st = self.state + (f":{self.substate}" if self.state == "Hold" and self.substate is not None else "")
        parts = [st, f"MPos:0.000,0.000,{z:.3f}", f"Bf:{PLANNER_BLOCKS - len(self.planner)},"
                 f"{RX_BUFFER - len(self._rxbuf)}", f"FS:{v * 60:.0f},0"]
        if self.limit_pressed or z <= self.limit_low_mm + 1e-9:
            parts.append("Pn:Z")
        # report.c: WCO every few reports, and at once after it changed
        if self._status_n % 10 == 1 or self._wco_shown != self.wco:
            self._wco_shown = self.wco
            parts.append(f"WCO:0.000,0.000,{self.wco:.3f}")
        self._line("<" + "|".join(parts) + ">")

    # ------------------------------------------------------------------- lines
    def _execute(self, line: str, t: float) -> None:
        self.received.append((t, line))
        s = grbl_line(line)
        if len(s) > LINE_BUFFER_SIZE - 1:
            self._line("error:11")
            return
        if not s:
            self._line("ok")
            return
        if s.startswith("$N"):
            self._startup_line(s)
            return
        if s == "$$":
            for k in sorted(self.settings):
                v = self.settings[k]
                if v is None:   # a firmware that does not list this one
                    continue
                self._line(f"${k}={v:.3f}" if isinstance(v, float) else f"${k}={v}")
            self._line("ok")
            return
        if s == "$X":
            if self.state == "Alarm":
                self.alarm = None
                self.state = "Idle"
                self._line("[MSG:Caution: Unlocked]")
            self._line("ok")
            return
        if s == "$H":
            if not self.settings[22]:
                self._line("error:5")
                return
            if self.state not in ("Idle", "Alarm"):
                self._line("error:8")
                return
            seek = float(self.settings[25]) / 60.0
            self.state = "Home"
            # $25=0 (GRBL accepts it): the seek never reaches the switch
            self._homing_until = t + abs(self.z) / seek + self.homing_s if seek > 0 else math.inf
            self.history.append(Segment(t, self.z, -float(self.settings[27]),
                                        seek, 1e6, kind="homing"))
            self._pending_ok_after_home = True
            return
        m = re.fullmatch(r"\$(\d+)=(-?\d+(?:\.\d*)?)", s)
        if m:
            if self.state not in ("Idle", "Alarm"):
                self._line("error:8")
                return
            k, v = int(m.group(1)), float(m.group(2))
            if k not in self.settings:
                self._line("error:3")
                return
            if v < 0 or (k == 0 and v < 3):   # settings.c: negative refused, step pulse >= 3 us
                self._line("error:4" if v < 0 else "error:6")
                return
            self.settings[k] = v
            self._line("ok")
            return
        if s.startswith("$J="):
            self._gcode(s[3:], t, jog=True)
            return
        if s.startswith("$"):
            self._line("error:3")
            return
        self._gcode(s, t, jog=False)

    def _soft_limit(self, t: float, jog: bool) -> None:
        """A target outside [-$132, 0] with $20=1: a jog is refused (error:15); a
        G-code line is never answered: ALARM:2 and the lock follow, and a reset
        flushes it. While moving GRBL first holds (decelerates, position kept)
        and raises the alarm once stopped (limits.c)."""
        if jog:
            self._line("error:15")
        elif self.state == "Run" and self.seg is not None:
            self._begin_hold(t)
            self._soft_limit_after_hold = True
        else:
            self._alarm(2, t)

    def _startup_line(self, s: str) -> None:
        """`$N` lists the startup lines, `$Nn=line` stores one (system.c)."""
        if s == "$N":
            for i, text in enumerate(self.startup):
                self._line(f"$N{i}={text}")
            self._line("ok")
            return
        m = re.fullmatch(r"\$N(\d+)=(.*)", s)
        if not m or int(m.group(1)) >= STARTUP_LINES:
            self._line("error:3")
            return
        if self.state not in ("Idle", "Alarm"):
            self._line("error:8")
            return
        self.startup[int(m.group(1))] = m.group(2)
        self._line("ok")

    def _gcode(self, s: str, t: float, jog: bool) -> None:
        words = re.findall(r"([A-Z])(-?\d*\.?\d*)", s)
        if "".join(a + b for a, b in words) != s:
            self._line("error:1")
            return
        if any(b in ("", "-", ".") for _, b in words):
            self._line("error:2")
            return
        if self.state == "Alarm" or (self.state == "Jog" and not jog) or self.state == "Home":
            self._line("error:9")
            return
        absolute, mm, motion, dwell, z, f = self._modal_abs, self._mm, None, None, None, None
        machine, offset = False, None   # G53 (this block in machine coordinates), G92 / G92.1
        for a, b in words:
            v = float(b)
            if a == "G":
                if v == 53:
                    machine = True
                elif v == 92:
                    offset = "set"
                elif abs(v - 92.1) < 1e-6:
                    offset = "clear"
                elif v == 90:
                    absolute = True
                elif v == 91:
                    absolute = False
                elif v == 21:
                    mm = True
                elif v == 20:
                    mm = False
                elif v in (0, 1):
                    motion = int(v)
                elif v == 4:
                    dwell = True
                else:
                    self._line("error:20")
                    return
            elif a == "Z":
                z = v
            elif a == "F":
                f = v
            elif a == "P":
                dwell = v if dwell else dwell
            elif a not in ("X", "Y", "N"):   # (X, Y: other axes; N: a line number)
                self._line("error:20")
                return
        if jog and (motion is not None or dwell is not None):
            self._line("error:16")
            return
        if not jog:
            self._modal_abs, self._mm = absolute, mm
        if offset is not None:
            self._set_offset(offset, z, mm)
            return
        if dwell is not None and not jog:
            p = [float(b) for a, b in words if a == "P"]
            if not p:
                self._line("error:28")
                return
            self.planner.append(("dwell", p[0]))
            self._line("ok")
            return
        if z is None:
            if jog:
                self._line("error:16")
                return
            self._line("ok")
            return
        scale = 1.0 if mm else 25.4
        target = self._target(z * scale, absolute, machine)
        zmax = float(self.settings[112]) / 60.0
        if motion == 0:
            v = zmax
        else:
            if f is None and (jog or self._feed is None):
                self._line("error:22")
                return
            if f is not None:
                if not jog:
                    self._feed = f * scale
                v = f * scale / 60.0
            else:
                v = self._feed / 60.0
            v = min(v, zmax)
        if v <= 0:
            self._line("error:4" if jog else "error:22")
            return
        if self.settings[20] and not (-float(self.settings[132]) - 1e-9 <= target <= 1e-9):
            self._soft_limit(t, jog)
            return
        self._last_v = v
        self.planner.append(("move", target, v, "jog" if jog else "G1"))
        self._line("ok")

    def _programmed_z(self) -> float:
        """Machine Z at the end of what is queued (the parser's position)."""
        if self.planner and self.planner[-1][0] == "move":
            return self.planner[-1][1]
        return self.seg.z1 if self.seg is not None and self.seg.kind != "hold" else self.z

    def _target(self, z_mm: float, absolute: bool, machine: bool) -> float:
        """A block's machine target: G53 machine Z, G90 work Z (+ the G92 offset), G91 a step."""
        if machine:
            return z_mm
        return z_mm + self.wco if absolute else self._programmed_z() + z_mm

    def _set_offset(self, how: str, z: float | None, mm: bool) -> None:
        """G92 Z<v>: the current programmed position becomes work Z v; G92.1 clears it."""
        if how == "clear":
            self.wco = 0.0
        elif z is None:
            self._line("error:26")
            return
        else:
            self.wco = self._programmed_z() - z * (1.0 if mm else 25.4)
        self._line("ok")

    # -------------------------------------------------------------------- loop
    def _tick(self, t: float) -> None:
        self._end_pause(t)
        if self._pause_until is None:
            self._update(t)

    def _receive(self, data: bytes, t: float) -> None:
        for b in data:
            if not self.powered:
                break
            if self._realtime(b, t):
                continue
            if len(self._rxbuf) >= RX_BUFFER:
                self.rx_overflow += 1
                continue
            self._rxbuf += bytes([b])
        self._process_lines(t)

    def _process_lines(self, t: float) -> None:
        while b"\n" in self._rxbuf and self.answering and self.powered:
            if self._pause_until is not None or self.critical or self._soft_limit_after_hold:
                return      # an alarm's pause, locked until reset, or braking for a soft limit: nothing is read
            if self._homing_until is not None or self._pending_ok_after_home:
                return      # $H blocks the protocol loop until the cycle ends
            if len(self.planner) >= PLANNER_BLOCKS:
                return      # planner full: GRBL stops reading until a block finishes
            raw, self._rxbuf = self._rxbuf.split(b"\n", 1)
            try:
                line = raw.decode("ascii").strip("\r")
            except UnicodeDecodeError:
                self._line("error:1")
                continue
            self._execute(line, t)
