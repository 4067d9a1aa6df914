"""The operator's device session, without Qt: the GRBL stage and the bath /
vacuum controller (devices/), or their pty emulators started in-process, a
status poller, one action at a time off the caller's thread, the emergency stop
and the guided workflow (which action is safe in which state).

Threads: every serial exchange runs in the poller thread or in the one action
thread, never in the caller's (the GUI's) thread, except the first byte of an
emergency stop (`!`, a real-time character: one non-blocking write). Results
reach the caller through two callbacks, called from those threads:

    on_status(snapshot: dict)     after every poll and every state change
    on_message(level, text)       'info' | 'warning' | 'error', one line

snapshot = {"state": "disconnected" | "connecting" | "ready" | "busy" | "lost",
            "homed": bool, "busy": action name or None, "job_step": str or None,
            "stage": {"state", "z_mm", "feed_mm_min", "alarm"} or None,
            "bath": {"T", "SP", "HEAT", "EN", "VAC", "TIMER", "FAULT"} or None,
            "former": the vacuum former's controller, the same fields, or None,
            "ports": {"stage": ..., "bath": ..., "former": ...}, "emulated": bool,
            "allowed": {action: bool}}

The guided workflow (`allowed`): connect only when disconnected (or after a
loss); home when the stage is Idle or in Alarm; jog and dip only after homing
in this session with the stage Idle (a reset during motion, ALARM:3, clears
`homed`); heat and vacuum with the controller connected; the forming job with
the former's controller connected (and, when a stage drives its clamp, after
homing with the stage Idle); nothing while another action runs or after the
port is lost. The emergency stop is always allowed.
"""
from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Callable
from fabsim.devices.bath import BathController
from fabsim.devices.bath_emulator import BathEmulator
from fabsim.devices.common import DeviceError, SimClock
from fabsim.devices.grbl import GrblStage
from fabsim.devices.grbl_emulator import GrblEmulator
from fabsim.devices.jobs import dip_params_from_report, DipJob, ThermoformJob, ThermoformParams
from fabsim.sim.errors import FabsimError

ACTIONS = ("connect", "disconnect", "home", "jog", "dip", "heat", "vacuum", "form", "estop")
POLL_S = 0.1             # wall seconds between stage status polls
BATH_EVERY = 5           # bath status every this many polls (also feeds its watchdog)
MAX_MISSED_POLLS = 3     # consecutive unanswered polls before the device counts as gone
BATH_WATCHDOG_FEED_S = 2.0   # device seconds between bath polls at most (its watchdog: 10 s)


class DeviceController:
    def __init__(self, on_status: Callable[[dict], None] | None = None,
                 on_message: Callable[[str, str], None] | None = None, poll_s: float = POLL_S):
        self.on_status = on_status or (lambda s: None)
        self.on_message = on_message or (lambda level, text: None)
        self.poll_s = float(poll_s)
        self.clock = None
        self.stage = None
        self.bath = None
        self.former = None                # the vacuum former's controller (same protocol, ROLE=FORMER)
        self.emulators: dict = {}         # 'stage' / 'bath' / 'former' -> emulator (emulated sessions)
        self.ports = {"stage": None, "bath": None, "former": None}
        self.state = "disconnected"
        self.homed = False
        self.busy: str | None = None
        self.job = None                   # the running devices.jobs job
        self.last_job = None              # its JobResult
        self.lost_why: str | None = None
        self.stage_status = None          # last GrblStatus
        self.bath_status: dict | None = None
        self.former_status: dict | None = None
        self._lock = threading.RLock()
        self._action: threading.Thread | None = None
        self._poller: threading.Thread | None = None
        self._poll_stop = threading.Event()
        self._stop = threading.Event()    # the running action's / job's stop request
        self._missed = 0
        self._estop_t = -1e9
        self.estop_log: list[dict] = []   # every emergency stop: time, what was done

    # ------------------------------------------------------------------ state
    def emulated(self) -> bool:
        return bool(self.emulators)

    def allowed(self) -> dict[str, bool]:
        st = self.stage_status.state if self.stage_status is not None else None
        idle = st == "Idle"
        live = self.state == "ready" and self.busy is None
        return {
            "connect": self.state in ("disconnected", "lost") and self.busy is None,
            "disconnect": self.state in ("ready", "lost") and self.busy is None,
            "home": live and self.stage is not None and (st in ("Idle", "Alarm") or self.stage.locked),
            "jog": live and self.homed and idle,
            "dip": live and self.homed and idle,
            "heat": live and self.bath is not None,
            "vacuum": live and self.bath is not None,
            "form": live and self.former is not None and (self.stage is None or (self.homed and idle)),
            "estop": True,
        }

    def snapshot(self) -> dict:
        s = self.stage_status
        stage = None if self.stage is None else {
            # (locked by ALARM:1/2, GRBL sends no reports: the last one shows the state before it)
            "state": "Alarm" if self.stage.locked else None if s is None else s.state + (
                f":{s.substate}" if s.substate is not None else ""),
            "z_mm": None if s is None else s.z, "feed_mm_min": None if s is None else s.feed_mm_min,
            "alarm": self.stage.alarm, "locked": self.stage.locked,
            "alarm_text": None if self.stage.alarm is None else self.stage.alarm_text()}
        return {"state": self.state, "homed": self.homed, "busy": self.busy,
                "job_step": None if self.job is None else self.job.step,
                "stage": stage, "bath": None if self.bath is None else self.bath_status,
                "former": None if self.former is None else self.former_status,
                "ports": dict(self.ports), "emulated": self.emulated(), "allowed": self.allowed()}

    def _emit(self) -> None:
        # under the lock: snapshots reach the view in the order of the changes they show
        # (a poll's snapshot cannot overtake the one that says an action started)
        with self._lock:
            try:
                self.on_status(self.snapshot())
            except Exception:  # a view's bug must not kill the poller
                pass

    def _say(self, level: str, text: str) -> None:
        try:
            self.on_message(level, text)
        except Exception:
            pass

    # ---------------------------------------------------------------- actions
    def _start(self, name: str, fn: Callable[[], str | None]) -> bool:
        """Run fn in the action thread; False (and nothing done) when not allowed."""
        with self._lock:
            if not self.allowed().get(name, False):
                return False
            self.busy = name
            self._stop = threading.Event()
            self._emit()

        def work():
            try:
                msg = fn()
                if msg:
                    self._say("info", msg)
            except DeviceError as exc:
                if exc.kind == "stopped" or (self._stop.is_set() and exc.kind in ("reset", "alarm", "error")):
                    self._say("warning", f"{name} stopped: {exc}")   # the stop's own consequence, not a fault
                elif exc.kind == "port_lost" or self._port_gone():
                    self._lost(str(exc))
                else:
                    self._say("error", f"{name}: {exc}")
            except FabsimError as exc:
                self._say("error", f"{name}: {exc.one_line()}")
            except Exception as exc:  # a bug: say it, keep the session
                self._say("error", f"{name}: {type(exc).__name__}: {exc}")
            finally:
                with self._lock:
                    self.busy = None
                    self.job = None
                    self._emit()

        self._action = threading.Thread(target=work, name=f"device-{name}", daemon=True)
        self._action.start()
        return True

    def wait_action(self, timeout_s: float = 30.0) -> bool:
        th = self._action
        if th is not None:
            th.join(timeout_s)
            return not th.is_alive()
        return True

    def connect(self, stage_port: str | None = None, bath_port: str | None = None, emulate: bool = False,
                time_scale: float | None = None, timeout_s: float = 2.0, former_port: str | None = None) -> bool:
        """Open the stage, the bath controller and the former's controller (those with
        a port), or start the three emulators on pseudo-terminals and open those
        (emulate=True)."""
        scale = float(time_scale if time_scale is not None else (20.0 if emulate else 1.0))
        stage_port = (stage_port or "").strip() or None
        bath_port = (bath_port or "").strip() or None
        former_port = (former_port or "").strip() or None
        if not emulate and not stage_port and not bath_port and not former_port:
            self._say("error", "connect: give the stage's port (and the bath/vacuum controller's), or Emulate")
            return False

        def go():
            self._teardown()
            self.state, self.lost_why, self.homed = "connecting", None, False
            self._emit()
            self.clock = SimClock(scale)
            sport, bport, fport = stage_port, bath_port, former_port
            try:
                if emulate:
                    self.emulators["stage"] = GrblEmulator(clock=self.clock).start()
                    self.emulators["bath"] = BathEmulator(clock=self.clock, t_initial=30.0, set_point=30.0).start()
                    self.emulators["former"] = BathEmulator(clock=self.clock, role="FORMER").start()
                    sport, bport, fport = (self.emulators[k].port for k in ("stage", "bath", "former"))
                said = []
                if sport:
                    st = GrblStage(sport, timeout_s=timeout_s, clock=self.clock, on_event=self._device_event)
                    self.stage = st
                    said.append(f"stage GRBL {st.connect(banner_wait_s=0.05 if emulate else 2.0)} on {sport}")
                    self.stage_status = st.status
                if bport:
                    b = BathController(bport, timeout_s=timeout_s, clock=self.clock, on_event=self._device_event)
                    self.bath = b
                    said.append(f"{b.connect()} ({b.role}) on {bport}")
                    self.bath_status = b.status()
                if fport:
                    fc = BathController(fport, timeout_s=timeout_s, clock=self.clock, on_event=self._device_event)
                    self.former = fc
                    said.append(f"{fc.connect()} ({fc.role}) on {fport}")
                    self.former_status = fc.status()
            except BaseException:
                self._teardown()
                self.state = "disconnected"
                raise
            self.ports = {"stage": sport, "bath": bport, "former": fport}
            self.state = "ready"
            self._start_poller()
            return ("connected to " + (" and ".join(said)) + (f" (emulated, time ×{scale:g})" if emulate else "")
                    + ("; home the stage before moving it" if self.stage is not None else ""))

        return self._start("connect", go)

    def disconnect(self) -> None:
        """Close the ports and stop the emulators (blocking, short)."""
        self._stop.set()
        if self._action is not None and self._action.is_alive() and self._action is not threading.current_thread():
            self._action.join(5.0)
        self._teardown()
        self.state = "disconnected"
        self._emit()

    def _teardown(self) -> None:
        self._poll_stop.set()
        if self._poller is not None and self._poller is not threading.current_thread():
            self._poller.join(2.0)
        self._poller = None
        for d in (self.stage, self.bath, self.former):
            if d is not None:
                try:
                    d.close()
                except Exception:
                    pass
        for e in self.emulators.values():
            try:
                e.stop()
            except Exception:
                pass
        self.stage = self.bath = self.former = None
        self.emulators = {}
        self.stage_status = self.bath_status = self.former_status = None
        self.ports = {"stage": None, "bath": None, "former": None}
        self.homed = False

    def home(self) -> bool:
        def go():
            s = self.stage.home()
            self.stage_status = s
            self.homed = True
            return f"homed: Z {s.z:.3f} mm"

        return self._start("home", go)

    def jog(self, dz_mm: float, feed_mm_min: float) -> bool:
        """One relative jog ($J=); returns when GRBL accepted it (the motion goes on)."""
        def go():
            self.stage.jog(float(dz_mm), float(feed_mm_min))
            return None

        return self._start("jog", go)

    def dip(self, report_path: str | Path, log_path: str | Path, **overrides) -> bool:
        """The dip job (devices/jobs.DipJob) with speed, depth and start gap from a
        hydrograph report.json, as `fabsim device dip --from-report` runs it.
        overrides: DipParams fields (start_z_mm, activation_s, hold_s, ...).
        The stage is homed already (the workflow requires it), so the job skips $H."""
        params = dip_params_from_report(report_path, **overrides)  # InputError -> the caller shows it
        params.home = False
        params.validate()

        def go():
            return self._run_job(DipJob(params, log_path, self.clock, self.stage, self.bath, stop=self._stop),
                                 "dip", (self.stage, self.bath))

        return self._start("dip", go)

    def form(self, log_path: str | Path, **params) -> bool:
        """The thermoforming job (devices/jobs.ThermoformJob, thesis §4.5.3): heat the
        sheet for the set time, lower the clamp (the stage, when connected), vacuum
        on, cool, vacuum off. params: ThermoformParams fields (heat_s, heater_c,
        cool_s, up_z_mm, work_z_mm, ...). The stage is homed already: no $H."""
        p = ThermoformParams(**params)
        p.home = False
        p.validate()  # InputError -> the caller shows it

        def go():
            return self._run_job(ThermoformJob(p, log_path, self.clock, self.former, self.stage, stop=self._stop),
                                 "forming", (self.stage, self.former))

        return self._start("form", go)

    def _run_job(self, job, what: str, drivers) -> str | None:
        """Run a devices/jobs job to its end (in the controller's thread): the drivers get
        their event hook back (the job took it for its log); a lost port ends the session,
        a stop or a fault is said. Returns the success line, or None."""
        self.job = job
        try:
            r = job.run()
        finally:
            for d in drivers:
                if d is not None:
                    d.listen(self._device_event)
        self.last_job = r
        if r.status == "done":
            return f"{what} done; log {r.log_path}"
        if self._port_gone():
            self._lost(r.message)
            return None
        self._say("warning" if r.status == "stopped" else "error", f"{what} {r.status}: {r.message}; log {r.log_path}")
        return None

    def heat(self, set_point_c: float, on: bool) -> bool:
        def go():
            self.bath.set_point(float(set_point_c))
            self.bath.heater(bool(on))
            self.bath_status = self.bath.status()
            return f"heater {'on' if on else 'off'}, set-point {set_point_c:.1f} °C"

        return self._start("heat", go)

    def vacuum(self, on: bool) -> bool:
        def go():
            self.bath.vacuum(bool(on))
            self.bath_status = self.bath.status()
            return f"vacuum pump {'on' if on else 'off'}"

        return self._start("vacuum", go)

    # ---------------------------------------------------------- emergency stop
    def estop(self) -> dict:
        """Stop everything now: the running action or job is told to stop (a job
        then runs its own safe stop), the stage gets a feed hold at once (one
        real-time byte, written from this thread), then, in a thread, the safe
        stop the jobs use: feed hold → Hold:0 → soft reset, heater and pump off
        (bath STOP). Returns the record (also kept in estop_log)."""
        rec = {"t_wall": time.perf_counter(), "actions": []}
        self._estop_t = rec["t_wall"]
        self._stop.set()
        st = self.stage
        if st is not None and not st.port_lost:
            try:
                st.feed_hold()
                rec["actions"].append("stage: feed hold")
            except Exception as exc:
                rec["actions"].append(f"stage: feed hold failed: {exc}")
        self.estop_log.append(rec)

        def rest():
            acts = []
            if st is not None and not st.port_lost:
                acts += [f"stage: {a}" for a in st.stop_motion()]
                if st.alarm is not None:
                    self.homed = False
            for name, b in (("bath", self.bath), ("former", self.former)):
                if b is not None:
                    acts += [f"{name}: {a}" for a in b.safe_off()] if not b.port_lost else [
                        f"{name}: port lost; the firmware watchdog switches heater and pump off"]
            rec["actions"] += acts
            rec["done_wall"] = time.perf_counter()
            if self.stage is None and self.bath is None and self.former is None:
                self._say("warning", "EMERGENCY STOP: no device connected")
            else:
                self._say("warning", "EMERGENCY STOP: " + "; ".join(rec["actions"])
                          + ("; home the stage again (position lost)" if not self.homed and st is not None else ""))
            self._emit()

        threading.Thread(target=rest, name="device-estop", daemon=True).start()
        return rec

    # ---------------------------------------------------------------- polling
    def _start_poller(self) -> None:
        self._poll_stop = threading.Event()
        self._missed = 0
        self._poller = threading.Thread(target=self._poll_loop, name="device-poller", daemon=True)
        self._poller.start()

    def _poll_loop(self) -> None:
        # the bath controller's watchdog (10 s of its own time) wants a command at least every
        # second or two of device time: with an emulator's fast clock that is more often than
        # BATH_EVERY stage polls (PROTOCOL.md §2)
        bath_every = min(self.poll_s * BATH_EVERY, self.clock.wall(BATH_WATCHDOG_FEED_S) if self.clock else 1.0)
        tick = min(self.poll_s, bath_every)
        next_stage = next_bath = 0.0
        while not self._poll_stop.wait(tick):
            if self._port_gone():
                self._lost(None)
                return
            now = time.perf_counter()
            polled_stage = self.stage is not None and now >= next_stage
            try:
                if polled_stage:
                    next_stage = now + self.poll_s - 0.5 * tick
                    self.stage_status = self.stage.query_status(timeout_s=min(0.5, self.stage.timeout_s))
                    if self.stage.alarm is not None and self.stage_status.state == "Alarm":
                        self.homed = False
                if now >= next_bath and (self.bath is not None or self.former is not None):
                    next_bath = now + bath_every - 0.5 * tick
                    if self.bath is not None:
                        self.bath_status = self.bath.status()
                    if self.former is not None:
                        self.former_status = self.former.status()
                self._missed = 0
            except DeviceError as exc:
                if exc.kind == "port_lost" or self._port_gone():
                    self._lost(str(exc))
                    return
                if exc.kind == "alarm":   # locked by a limit alarm: silent by design, not a lost device
                    self.homed = False
                    self._missed = 0
                    self._emit()
                    continue
                self._missed += 1
                if self._missed >= MAX_MISSED_POLLS:
                    self._lost(f"no answer to {MAX_MISSED_POLLS} status polls in a row ({exc})")
                    return
            if polled_stage or self.stage is None:  # the view at the stage's poll rate
                self._emit()

    def _port_gone(self) -> bool:
        return any(d is not None and d.port_lost for d in (self.stage, self.bath, self.former))

    def _device_event(self, kind: str, data: dict) -> None:
        if kind == "alarm":
            self.homed = False
            after_stop = time.perf_counter() - self._estop_t < 3.0   # e.g. ALARM:3/6 of the stop's reset
            self._say("warning" if after_stop else "error", f"stage: {data.get('message')}; {data.get('advice')}")
        elif kind == "bath_event":
            self._say("warning", f"bath/vacuum controller: {data.get('line')}")

    def _lost(self, why: str | None) -> None:
        """A device vanished: one message, every control but Connect disabled."""
        with self._lock:
            if self.state == "lost":
                return
            self.state = "lost"
            self.homed = False
            self._stop.set()
        self._poll_stop.set()
        gone = []
        if self.stage is not None and self.stage.port_lost:
            gone.append(f"the stage ({self.ports['stage']}: {self.stage.port_lost})")
        if self.bath is not None and self.bath.port_lost:
            gone.append(f"the bath/vacuum controller ({self.ports['bath']}: {self.bath.port_lost})")
        if self.former is not None and self.former.port_lost:
            gone.append(f"the former's controller ({self.ports['former']}: {self.former.port_lost})")
        what = " and ".join(gone) or f"a device ({why})"
        self.lost_why = what
        self._say("error", f"Lost {what}. The device controls are off: check the cable and the power, then "
                  "Connect again. A stage with its own supply may still be moving: use its hardware stop.")
        self._emit()
