"""Device jobs: logged sequences the GUI and `fabsim device ...` both run.

`DipJob` (thesis §3.4): home, go to the start height over the film, check the
bath temperature, wait the activation time (§3.6.1: 20 s after spraying the
activator), dip at the simulated speed v_d to the simulated depth, hold, raise.
`ThermoformJob` (§4.5.3): heat the sheet for the set time, lower the clamp onto
the mold, vacuum on, cool, vacuum off.

Every step, command and fault goes into a JSON-lines log written as the job
runs: `<log>.partial`, flushed and fsync'ed per line, renamed atomically to
`<log>` when the job ends, however it ends (done, fault, stop). A process killed
mid-job leaves the `.partial` file. On a fault (port lost, alarm, no answer in
time, temperature out of range, stop pressed) the job stops motion (feed hold,
then soft reset), switches heater and pump off, logs what happened and returns
a JobResult saying so; it never raises for a device fault.
"""
from __future__ import annotations

import json
import math
import os
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from fabsim.sim.errors import InputError
from fabsim.sim.files import check_output_file, make_parents, os_problem, read_input_text, replace_file
from fabsim.sim.hydrographics.inputs import HydrographInputs
from fabsim.sim.options import NON_NEGATIVE, POSITIVE, Range, between, option, option_name, options, same_option

from fabsim.devices.bath import BathController
from fabsim.devices.common import DeviceError, json_ready, SimClock, StopRequested
from fabsim.devices.grbl import GrblStage, GrblStatus, HOMING_SETTINGS, MOTION_SETTINGS, move_line


def is_job_log(path: Path) -> bool:
    """Is the existing file `path` a job log (its first line one of JobLog's records), or empty?"""
    try:
        with open(path, "rb") as fh:
            first = fh.readline(65536)
        if not first:
            return True  # empty: nothing to lose
        rec = json.loads(first)
    except (OSError, ValueError, RecursionError):
        return False
    return isinstance(rec, dict) and {"t_s", "wall", "event"} <= rec.keys()


def check_log_path(path: str | Path, option: str = "--log") -> Path:
    """The log's target (links followed) if a job may write it: a new name, or a
    job log written before (is_job_log); InputError naming `option` otherwise
    (a folder, a device, someone else's file). Checked before the job starts."""
    return check_output_file(path, option, ours=is_job_log, what="a fabsim job log")


class JobLog:
    """JSON lines, one object per event: {"t_s": sim seconds since start, "wall": ISO time, "event": ...}."""

    def __init__(self, path: str | Path, clock: SimClock, option: str = "--log"):
        self.given = f"{option} {path}"
        self.path = check_log_path(path, option)
        make_parents(self.path.parent, self.given)
        self.partial = self.path.with_name(self.path.name + ".partial")
        self.clock = clock
        self.t0 = clock.now()
        self._f = self._open_partial()
        self._lock = threading.Lock()
        self.closed = False

    def _open_partial(self):
        # a .partial left by a killed job is ours to replace; a link there is removed,
        # never written through
        try:
            if os.path.lexists(self.partial):
                if not (self.partial.is_symlink() or self.partial.is_file()):
                    raise InputError(self.given, f"{self.partial.name} beside it is not a file fabsim can replace")
                self.partial.unlink()
            fd = os.open(self.partial, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0), 0o666)
        except OSError as exc:
            raise InputError(self.given, f"cannot write the log ({os_problem(exc)})") from None
        return os.fdopen(fd, "w", encoding="utf-8")

    def write(self, event: str, **data) -> None:
        rec = {"t_s": round(self.clock.now() - self.t0, 4),
               "wall": time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime()) + f".{int(time.time() * 1000) % 1000:03d}Z",
               "event": event}
        rec.update(json_ready(data))
        with self._lock:
            if self.closed:
                return
            self._f.write(json.dumps(rec, default=str) + "\n")
            self._f.flush()
            os.fsync(self._f.fileno())

    def close(self) -> Path:
        """Rename the finished log over its target (only a regular file, see replace_file)."""
        with self._lock:
            if self.closed:
                return self.path
            self.closed = True
            self._f.flush()
            os.fsync(self._f.fileno())
            self._f.close()
            replace_file(self.partial, self.path, self.given, kept=f"the log is kept as {self.partial}")
        return self.path


@dataclass
class JobResult:
    job: str
    status: str                 # done | fault | stopped
    message: str
    log_path: str
    fault_kind: str | None = None
    safe_stop: list = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.status == "done"


DIP = "dip"
FORMING = "forming"

# Waits the firmware can time (the bath controller's TIMER takes at most a day)
# and a job can sensibly hold the machine for; the thesis' are 5 s to 5 min.
MAX_WAIT_S = 86400.0
# Feeds GRBL can be sent in a line (it clamps them to $112 anyway)
FEED_RANGE = between(0, 1e5, lo_open=True)
FINITE = Range()


def check_option_ranges(params) -> None:
    """Every field of a job's parameters inside its Option.range, named as the
    command line spells it (InputError, one line)."""
    for f, opt in options(type(params)):
        v = getattr(params, f.name)
        if opt.range is None or isinstance(v, bool) or opt.range.contains(v):
            continue
        text = opt.range.text()
        where = f"in {text}" if text[0] in "[(" else text
        unit = f" {opt.unit}" if opt.unit else ""
        raise InputError(None, f"{option_name(type(params), f.name)} must be {where}{unit} (got {v!r})")


@dataclass
class DipParams:
    """A dip (thesis §3.4). Machine Z in mm (GRBL: Z = -pull-off at home, down is negative)."""
    speed_mm_s: float = same_option(HydrographInputs, "dip_speed_mm_s", cli="--speed", group=DIP,
                                    range=between(0, 10, lo_open=True),
                                    help="dip speed v_d, mm/s ({default}; §3.4): the simulated dip speed")
    depth_mm: float = option(60.0, unit="mm", range=POSITIVE, default_text="the simulation's dip.depth_mm",
                             help="immersion depth from first contact (first contact -> fully under)", cli="--depth",
                             group=DIP)
    start_z_mm: float = option(-100.0, unit="mm", cli="--start-z", group=DIP, range=FINITE,
                               help="stage Z (machine mm, negative down) with the object at its calibrated pose "
                                    "({default})")
    start_gap_mm: float = option(5.0, unit="mm", range=NON_NEGATIVE, cli="--gap", group=DIP,
                                 help="object's lowest point above the water at --start-z, mm (the simulation's "
                                      "pose.start_gap_mm; {default})")
    overtravel_mm: float = option(2.0, unit="mm", range=NON_NEGATIVE, cli="--overtravel", group=DIP,
                                  help="go this much deeper at the same speed")
    activation_s: float = option(20.0, unit="s", range=between(0, MAX_WAIT_S), cli="--activation", group=DIP,
                                 help="wait after spraying the activator (§3.6.1)")
    hold_s: float = option(5.0, unit="s", range=between(0, MAX_WAIT_S), help="stay down", cli="--hold", group=DIP)
    approach_feed_mm_min: float = option(600.0, unit="mm/min", range=FEED_RANGE, help="feed to the start height")
    raise_feed_mm_min: float = option(600.0, unit="mm/min", range=FEED_RANGE, help="feed raising the object")
    # the bath controller's set-point range (devices/PROTOCOL.md)
    bath_temp_c: float = option(30.0, unit="°C", help="bath temperature (§3.4)", cli="--bath-temp", group=DIP,
                                range=between(0, 60))
    bath_tol_c: float = option(2.0, unit="°C", range=POSITIVE, help="allowed deviation", cli="--bath-tolerance",
                               group=DIP)
    home: bool = option(True, help="skip homing ($H)", cli="--no-home", group=DIP)
    poll_s: float = option(1.0, unit="s", help="simulated seconds between status polls while waiting")

    def validate(self) -> None:
        for name in ("speed_mm_s", "depth_mm", "approach_feed_mm_min", "raise_feed_mm_min", "bath_tol_c"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(None, f"{option_name(DipParams, name)} must be a "
                                 f"positive number (got {v})")
        for name in ("start_z_mm", "start_gap_mm", "overtravel_mm", "activation_s", "hold_s", "bath_temp_c"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise InputError(None, f"{option_name(DipParams, name)} must be a finite number (got {v})")
        if self.start_gap_mm < 0:
            raise InputError(None, f"start gap {self.start_gap_mm:g} mm: the object must start above the water")
        if self.speed_mm_s > 10:
            raise InputError(None, f"--speed {self.speed_mm_s:g} mm/s is outside the dipping motor's 0-10 mm/s "
                             "(thesis §3.4)")
        if self.activation_s < 0 or self.hold_s < 0 or self.overtravel_mm < 0:
            raise InputError(None, f"--activation, --hold and --overtravel must be >= 0 (got {self.activation_s:g}, "
                             f"{self.hold_s:g}, {self.overtravel_mm:g})")
        check_option_ranges(self)

    @property
    def contact_z(self) -> float:
        return self.start_z_mm - self.start_gap_mm

    @property
    def bottom_z(self) -> float:
        return self.start_z_mm - self.start_gap_mm - self.depth_mm - self.overtravel_mm




def temperature_text(t: float | None) -> str:
    """A controller's reading for a message: None is no reading (T=nan on the wire)."""
    return "no reading" if t is None else f"{t:.1f} °C"


def clamp_feed(feed_mm_min: float, max_mm_min: float, what: str) -> tuple[float, str | None]:
    """GRBL runs a Z move at min(F, $112) without saying so: the feed a job
    sends (mm/min), and a warning when it is lower than asked."""
    if feed_mm_min <= max_mm_min:
        return feed_mm_min, None
    return max_mm_min, (f"{what} {feed_mm_min:g} mm/min is above the stage's max rate $112 = {max_mm_min:g} mm/min: "
                        f"it runs at {max_mm_min:g} mm/min")


def dip_params_from_report(path: str | Path, **overrides) -> DipParams:
    """DipParams from `fabsim hydrograph`'s report.json: speed (dip.speed_mm_s),
    depth (dip.depth_mm: first contact to fully under) and the start gap
    (pose.start_gap_mm); `overrides` (not None) win."""
    p = Path(path)
    text = read_input_text(p, "report")
    try:
        rep = json.loads(text)
        kw = {"speed_mm_s": float(rep["dip"]["speed_mm_s"]), "depth_mm": float(rep["dip"]["depth_mm"])}
        gap = rep.get("pose", {}).get("start_gap_mm")
        if gap is not None:
            kw["start_gap_mm"] = float(gap)
    except (ValueError, KeyError, TypeError, AttributeError, RecursionError) as exc:
        raise InputError(p, f"not a hydrograph report.json with dip.speed_mm_s and dip.depth_mm "
                         f"({type(exc).__name__}: {' '.join(str(exc).split())[:80]})") from None
    kw.update({k: v for k, v in overrides.items() if v is not None})
    return DipParams(**kw)


def dip_depth_profile(params: DipParams, accel_mm_s2: float, dt_s: float = 0.1):
    """The commanded immersion depth against time after first contact, as the
    stage executes `G1 Z<bottom> F<60 v>` from rest at start_z with acceleration
    a (GRBL's trapezoid): returns (t, depth) arrays over the simulated dip."""
    import numpy as np

    v, a = params.speed_mm_s, accel_mm_s2
    L = params.start_gap_mm + params.depth_mm + params.overtravel_mm
    vp = min(v, math.sqrt(a * L))
    ta = vp / a
    def dist(t):
        t = np.asarray(t, dtype=float)
        tc = (L - vp * ta) / vp
        d = np.where(t < ta, 0.5 * a * t * t, 0.5 * vp * ta + vp * (t - ta))
        td = t - ta - tc
        return np.where(td > 0, np.minimum(L, 0.5 * vp * ta + vp * tc + vp * td - 0.5 * a * td * td), d)
    # time of contact: distance = gap
    tt = np.linspace(0, 2 * ta + L / vp, 20001)
    dd = dist(tt)
    t_contact = float(np.interp(params.start_gap_mm, dd, tt))
    t = np.arange(0.0, params.depth_mm / v + 1e-9, dt_s)
    return t, dist(t_contact + t) - params.start_gap_mm


class _Job:
    name = "job"

    def __init__(self, log_path, clock: SimClock, stage: GrblStage | None = None, bath: BathController | None = None,
                 stop: threading.Event | None = None):
        self.clock = clock
        self.stage = stage
        self.bath = bath
        self.stop = stop or threading.Event()
        self.log_path = Path(log_path)
        self.log: JobLog | None = None
        self.step = "start"

    def _device_event(self, kind: str, data: dict) -> None:
        if self.log is not None:
            self.log.write("device", kind=kind, **data)

    def _check_stop(self) -> None:
        if self.stop.is_set():
            raise StopRequested(f"stop pressed during {self.step}")

    def _set_step(self, step: str, **data) -> None:
        self._check_stop()
        self.step = step
        self.log.write("step", step=step, **data)

    def _log_status(self, s: GrblStatus) -> None:
        self.log.write("stage", state=s.state + (f":{s.substate}" if s.substate is not None else ""),
                       z_mm=s.z, feed_mm_min=s.feed_mm_min)

    def _wait(self, sim_s: float, check_bath=None) -> None:
        """Wait sim_s simulated seconds, polling the devices (which also feeds
        the bath controller's watchdog) and honouring stop."""
        end = self.clock.now() + sim_s
        poll = getattr(self.params, "poll_s", 1.0)
        while True:
            self._check_stop()
            if self.stage is not None:
                s = self.stage.query_status()
                if s.state == "Alarm" or self.stage.alarm is not None:
                    raise DeviceError("alarm", self.stage.alarm_text())
            if self.bath is not None:
                st = self.bath.status()
                self.bath.check_events()
                if check_bath is not None:
                    check_bath(st)
            left = end - self.clock.now()
            if left <= 0:
                return
            if not self.clock.sleep(min(poll, left), self.stop):
                self._check_stop()

    def preflight(self) -> None:
        """Checks against the connected devices before anything is written (InputError)."""

    def run(self) -> JobResult:
        self.preflight()
        self.log = JobLog(self.log_path, self.clock)
        self.log.write("job", job=self.name, params=asdict(self.params),
                       devices={"stage": getattr(self.stage, "port", None) if self.stage else None,
                                "bath": getattr(self.bath, "port", None) if self.bath else None})
        for dev in (self.stage, self.bath):
            if dev is not None:
                dev.listen(self._device_event)
        status, message, kind, safe = "done", "", None, []
        try:
            self._steps()
            message = f"{self.name} done"
        except StopRequested as exc:
            status, message, kind = "stopped", str(exc), "stopped"
        except DeviceError as exc:
            status, message, kind = "fault", f"{exc.kind.replace('_', ' ')} during {self.step}: {exc}", exc.kind
        except Exception as exc:  # a bug must still stop the machine and keep the log
            status, message, kind = "fault", f"internal error during {self.step}: {type(exc).__name__}: {exc}", "internal"
        if status != "done":
            self.log.write("fault", kind=kind, step=self.step, message=message)
            safe = self._safe_stop()
            self.log.write("safe_stop", actions=safe)
            if any("raised ALARM" in a for a in safe):
                message += "; the reset interrupted motion (ALARM:3): re-home before the next job"
            if self.stage is not None and not self.stage.port_lost and any(
                    "failed" in a or "not confirmed" in a for a in safe if a.startswith("stage")):
                message += "; the stage did not confirm that it stopped: check the machine"
            if self.stage is not None and self.stage.port_lost:
                message += ("; the stage's port is gone, so it could not be told to stop: check the machine "
                            "(a controller that lost its USB power has stopped; one with its own supply may not)")
        counts = {name: dev.counts() for name, dev in (("stage", self.stage), ("bath", self.bath)) if dev is not None}
        self.log.write("end", status=status, message=message, device_lines=counts)
        path = self.log.close()
        return JobResult(self.name, status, message, str(path), kind, safe)

    def _safe_stop(self) -> list[str]:
        done = []
        if self.stage is not None:
            if self.stage.port_lost:
                done.append(f"stage: port lost ({self.stage.port_lost}); feed hold and reset not possible")
            else:
                done += [f"stage: {a}" for a in self.stage.stop_motion()]
        if self.bath is not None:
            done += self.bath.safe_off() if not self.bath.port_lost else [
                "bath: port lost; the firmware watchdog switches heater and pump off"]
        return done


class DipJob(_Job):
    name = "dip"

    def __init__(self, params: DipParams, log_path, clock: SimClock, stage: GrblStage,
                 bath: BathController | None = None, stop: threading.Event | None = None):
        params.validate()
        super().__init__(log_path, clock, stage, bath, stop)
        self.params = params

    def plan(self) -> dict:
        """The moves the dip will issue, checked against the controller's settings."""
        p, st = self.params, self.stage
        st.check_settings(MOTION_SETTINGS + (HOMING_SETTINGS if p.home else ()))
        a = st.setting(122)
        vmax = st.setting(112) / 60.0
        travel = st.setting(132)
        if p.speed_mm_s > vmax:
            raise InputError(None, f"--speed {p.speed_mm_s:g} mm/s exceeds the stage's max rate $112 = "
                             f"{vmax * 60:g} mm/min")
        ramp = p.speed_mm_s ** 2 / (2 * a)
        if p.start_gap_mm < ramp:
            raise InputError(None, f"the object starts {p.start_gap_mm:g} mm above the water but the stage needs "
                             f"{ramp:.2f} mm to reach {p.speed_mm_s:g} mm/s ($122 = {a:g} mm/s²): raise the start "
                             "height so it enters the film at the simulated speed")
        if p.overtravel_mm < ramp:
            raise InputError(None, f"overtravel {p.overtravel_mm:g} mm is shorter than the stage's braking distance "
                             f"{ramp:.2f} mm: it would slow down before the simulated depth")
        if p.bottom_z < -travel or p.start_z_mm > 0:
            raise InputError(None, f"the dip goes from Z {p.start_z_mm:g} to {p.bottom_z:g} mm but the stage "
                             f"travels 0..-{travel:g} mm ($132)")
        approach, w1 = clamp_feed(p.approach_feed_mm_min, vmax * 60, "the approach feed")
        lift, w2 = clamp_feed(p.raise_feed_mm_min, vmax * 60, "the raise feed")
        self.feeds = {"approach": approach, "dip": p.speed_mm_s * 60.0, "raise": lift}
        return {"start_z_mm": p.start_z_mm, "contact_z_mm": p.contact_z, "bottom_z_mm": p.bottom_z,
                "dip_feed_mm_min": p.speed_mm_s * 60.0, "accel_mm_s2": a, "ramp_mm": ramp,
                "dip_time_s": p.depth_mm / p.speed_mm_s,
                "commands": [move_line(p.start_z_mm, approach), move_line(p.bottom_z, p.speed_mm_s * 60.0),
                             move_line(p.start_z_mm, lift)],
                "warnings": [w for w in (w1, w2) if w]}

    def preflight(self) -> None:
        self.plan()

    def _check_bath(self, st: dict) -> None:
        p = self.params
        t = st["T"]
        if st.get("FAULT", "NONE") != "NONE":
            raise DeviceError("temperature", f"bath controller fault {st['FAULT']} (T = {temperature_text(t)})")
        if t is None:
            raise DeviceError("temperature", "the bath controller gives no temperature reading")
        if abs(t - p.bath_temp_c) > p.bath_tol_c:
            raise DeviceError("temperature", f"bath at {t:.1f} °C, outside {p.bath_temp_c:g} ± {p.bath_tol_c:g} °C")

    def _move(self, z: float, feed: float, what: str) -> None:
        s = self.stage.query_status()
        dist = abs(z - (s.z or 0.0))
        self.log.write("command", line=move_line(z, feed), what=what)
        self.stage.move_z(z, feed)
        a = self.stage.setting(122)
        expect = dist / (feed / 60.0) + 2 * (feed / 60.0) / a
        self.stage.wait_idle(1.5 * expect + 2.0, poll_s=max(0.01, self.clock.wall(min(0.25, self.params.poll_s))),
                             stop=self.stop, on_status=self._log_status, doing=what)

    def _steps(self) -> None:
        p = self.params
        plan = self.plan()
        self.log.write("plan", **plan)
        for w in plan["warnings"]:
            self.log.write("warning", message=w)
        if p.home:
            self._set_step("home")
            self.log.write("command", line="$H")
            self.stage.home()
        else:
            self._set_step("unlock")
            if self.stage.status and self.stage.status.state == "Alarm":
                self.stage.unlock()
        self._set_step("go to start height", z_mm=p.start_z_mm)
        self._move(p.start_z_mm, self.feeds["approach"], "approach")
        if self.bath is not None:
            self._set_step("check bath temperature", target_c=p.bath_temp_c, tol_c=p.bath_tol_c)
            st = self.bath.status()
            self.log.write("bath", **st)
            self._check_bath(st)
        else:
            self.log.write("warning", message="no bath controller: temperature not checked")
        self._set_step("wait activation", seconds=p.activation_s)
        self._wait(p.activation_s, self._check_bath if self.bath is not None else None)
        self._set_step("dip", speed_mm_s=p.speed_mm_s, depth_mm=p.depth_mm, to_z_mm=p.bottom_z)
        if self.bath is not None:
            self._check_bath(self.bath.status())
        self._move(p.bottom_z, p.speed_mm_s * 60.0, "dip")
        self._set_step("hold", seconds=p.hold_s)
        self._wait(p.hold_s, None)
        self._set_step("raise", z_mm=p.start_z_mm)
        self._move(p.start_z_mm, self.feeds["raise"], "raise")


@dataclass
class ThermoformParams:
    """Vacuum forming on the former (thesis §4.5.3)."""
    heat_s: float = option(300.0, unit="s", range=between(0, MAX_WAIT_S, lo_open=True), cli="--heat-time",
                           group=FORMING,
                           help="heating time, s ({default}; §4.5.3: 5 min, as when the material was measured)")
    # the former controller's set-point range (devices/PROTOCOL.md)
    heater_c: float = option(150.0, unit="°C", help="heater set-point", cli="--heater-temp", group=FORMING,
                             range=between(0, 250))
    min_sheet_c: float = option(0.0, unit="°C", cli="--min-temp", group=FORMING, range=between(0, 250),
                                help="the reading must reach this before lowering, °C ({default}: off)")
    max_c: float = option(250.0, unit="°C", help="above this at any time: fault")
    up_z_mm: float = option(-10.0, unit="mm", help="clamp Z while heating", cli="--up-z", group=FORMING,
                            range=FINITE)
    work_z_mm: float = option(-120.0, unit="mm", help="clamp Z on the mold", cli="--work-z", group=FORMING,
                              range=FINITE)
    lower_feed_mm_min: float = option(600.0, unit="mm/min", range=FEED_RANGE, help="clamp feed", cli="--lower-feed",
                                      group=FORMING)
    cool_s: float = option(60.0, unit="s", range=between(0, MAX_WAIT_S), help="vacuum on while cooling", cli="--cool-time",
                           group=FORMING)
    home: bool = option(True, help="skip homing ($H)", cli="--no-home", group=FORMING)
    poll_s: float = option(1.0, unit="s", help="simulated seconds between status polls while waiting")

    def validate(self) -> None:
        check_option_ranges(self)
        for name, v in asdict(self).items():
            if isinstance(v, float) and not math.isfinite(v):
                raise InputError(None, f"{name} must be finite (got {v})")


class ThermoformJob(_Job):
    name = "thermoform"

    def __init__(self, params: ThermoformParams, log_path, clock: SimClock, former: BathController,
                 stage: GrblStage | None = None, stop: threading.Event | None = None):
        params.validate()
        super().__init__(log_path, clock, stage, former, stop)
        self.params = params
        self.feed, self.feed_warning = params.lower_feed_mm_min, None

    def preflight(self) -> None:
        p, st = self.params, self.stage
        if st is None:
            return
        st.check_settings(MOTION_SETTINGS + (HOMING_SETTINGS if p.home else ()))
        travel = st.setting(132)
        for opt, z in (("--up-z", p.up_z_mm), ("--work-z", p.work_z_mm)):
            if not -travel <= z <= 0:
                raise InputError(None, f"{opt} {z:g} mm is outside the stage's travel 0..-{travel:g} mm ($132)")
        self.feed, self.feed_warning = clamp_feed(p.lower_feed_mm_min, st.setting(112), "--lower-feed")

    def _check_heater(self, st: dict) -> None:
        if st.get("FAULT", "NONE") != "NONE":
            raise DeviceError("temperature", f"former controller fault {st['FAULT']} (T = {temperature_text(st['T'])})")
        if st["T"] is None:
            raise DeviceError("temperature", "the former's controller gives no temperature reading")
        if float(st["T"]) > self.params.max_c:
            raise DeviceError("temperature", f"sheet heater at {st['T']:.1f} °C, above {self.params.max_c:g} °C")

    def _steps(self) -> None:
        p, b = self.params, self.bath
        if self.stage is not None:
            if self.feed_warning:
                self.log.write("warning", message=self.feed_warning)
            if p.home:
                self._set_step("home")
                self.stage.home()
            self._set_step("clamp up", z_mm=p.up_z_mm)
            self.log.write("command", line=move_line(p.up_z_mm, self.feed))
            self.stage.move_z(p.up_z_mm, self.feed)
            self.stage.wait_idle(abs(p.work_z_mm - p.up_z_mm) * 60 / self.feed * 3 + 200, stop=self.stop,
                                 on_status=self._log_status, doing="clamp up")
        self._set_step("heat", seconds=p.heat_s, set_point_c=p.heater_c)
        b.set_point(p.heater_c)
        b.timer(p.heat_s)
        self.log.write("command", device="former", line=f"SP {p.heater_c:.2f}; TIMER {p.heat_s:.1f}")
        self._wait(p.heat_s, self._check_heater)
        st = b.status()
        self.log.write("former", **st)
        if p.min_sheet_c > 0 and (st["T"] is None or st["T"] < p.min_sheet_c):
            raise DeviceError("temperature", f"after {p.heat_s:g} s the heater reads {temperature_text(st['T'])}, below "
                              f"{p.min_sheet_c:g} °C")
        b.heater(False)
        self._set_step("lower", z_mm=p.work_z_mm)
        if self.stage is not None:
            self.log.write("command", line=move_line(p.work_z_mm, self.feed))
            self.stage.move_z(p.work_z_mm, self.feed)
            t = abs(p.work_z_mm - p.up_z_mm) / (self.feed / 60.0)
            self.stage.wait_idle(2 * t + 5, poll_s=max(0.01, self.clock.wall(0.25)), stop=self.stop,
                                 on_status=self._log_status, doing="lower")
        else:
            self.log.write("operator", message="lower the clamp onto the mold now (handle)")
        self._set_step("vacuum on")
        b.vacuum(True)
        self._set_step("cool", seconds=p.cool_s)
        self._wait(p.cool_s, self._check_heater)
        self._set_step("vacuum off")
        b.vacuum(False)
