"""`fabsim device ...`: drive the dipping stage, the bath and the vacuum former
(devices/), or their emulators with --emulate, and calibrate the object's pose
from a depth scan. Kept out of cli.py; cli.py only calls add_device_command(sub).

Exit codes: 0 done, 2 bad input (one line, nothing written), 3 device fault
(the job stopped the machine; the job log says what happened), 130 stopped
(Ctrl-C: the job stops the machine first).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import threading
import time
from pathlib import Path
from fabsim.devices import calibration as cal
from fabsim.devices.bath import BathController
from fabsim.devices.bath_emulator import BathEmulator
from fabsim.devices.common import json_ready, TIME_SCALE_RANGE, SimClock
from fabsim.devices.grbl import GrblStage, HOMING_SETTINGS, MOTION_SETTINGS
from fabsim.devices.grbl_emulator import GrblEmulator
from fabsim.app.cli.options import add_options, inputs_from_args, option_values
from fabsim.devices.jobs import check_log_path, DIP, dip_params_from_report, DipJob, DipParams, FORMING, ThermoformJob, ThermoformParams
from fabsim.sim.errors import InputError
from fabsim.sim.base_cut import BASE_CUT_AUTO, BASE_CUT_HELP, parse_base_cut
from fabsim.sim.model_io import UP_AXES, UP_DEFAULT_TEXT, UP_HELP

EXIT_DEVICE_FAULT = 3

# Connection option ranges. Baud: POSIX's lowest rate to Linux's highest
# (B4000000); GRBL and the bath controller run at 115200. Time scale: below it
# the emulators' waits overflow the wall clock; above it a status round trip (a
# few ms) outlasts the bath controller's 10 s watchdog in simulated time.
BAUD_RANGE = (50, 4_000_000)
TIMEOUT_RANGE = (0.0, 3600.0)
EMULATE_SECONDS_MAX = 30 * 86400.0


def _whole(lo: int, hi: int):
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number in {lo}..{hi}, got '{text}'") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"expected a whole number in {lo}..{hi}, got '{text}'")
        return v
    return parse


def _seconds(lo: float, hi: float, what: str):
    """A number in (lo, hi]: argparse names the option when it is not."""
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            v = math.nan
        if not (lo < v <= hi):
            raise argparse.ArgumentTypeError(f"expected {what} > {lo:g} and <= {hi:g}, got '{text}'")
        return v
    return parse


def _xyz(text: str):
    if text.lower() == "none":
        return None
    try:
        v = [float(x) for x in text.split(",")]
    except ValueError:
        v = []
    if len(v) != 3 or not all(math.isfinite(x) for x in v):
        raise InputError(None, f"--viewpoint must be X,Y,Z (mm, scan frame) or none (got '{text}')")
    return v


def add_device_command(sub) -> None:
    d = sub.add_parser("device", help="dipping stage, bath and vacuum former over serial (or emulated); "
                       "scan calibration of the object's pose")
    ds = d.add_subparsers(dest="device_command", required=True)

    def conn(p, bath_name="--bath-port"):
        g = p.add_argument_group("connection")
        g.add_argument("--port", help="the stage's GRBL serial port (e.g. /dev/ttyUSB0)")
        g.add_argument(bath_name, dest="bath_port", help="the bath/former controller's serial port")
        g.add_argument("--baud", type=_whole(*BAUD_RANGE), default=115200, help="baud rate (115200)")
        g.add_argument("--timeout", type=_seconds(*TIMEOUT_RANGE, "seconds"), default=2.0,
                       help="seconds a device may take to answer (2)")
        g.add_argument("--emulate", action="store_true", help="run against the built-in emulators (pseudo-terminals)")
        g.add_argument("--time-scale", type=_seconds(*TIME_SCALE_RANGE, "a speed-up factor"), default=None,
                       help="emulated time runs this many times faster (default 20; --emulate only)")
        g.add_argument("--log", help="job log, JSON lines (default out/device/<job>-<time>.jsonl)")
        g.add_argument("--quiet", action="store_true", help="no progress on stderr")

    s = ds.add_parser("status", help="connect, print the banner, settings and state")
    conn(s)
    s.set_defaults(func=cmd_status)

    p = ds.add_parser("dip", help="the hydrographic dip (thesis §3.4): home, start height, bath check, activation "
                      "wait, dip at the simulated speed to the simulated depth, hold, raise")
    conn(p)
    g = p.add_argument_group(DIP)
    g.add_argument("--from-report", help="take speed, depth and start gap from `fabsim hydrograph`'s report.json")
    # None unless given: --from-report fills speed, depth and gap, DipParams the rest
    add_options(p, DipParams, groups={DIP: g}, given_only=True)
    p.set_defaults(func=cmd_dip)

    t = ds.add_parser("thermoform", help="vacuum forming (thesis §4.5.3): heat for the set time, lower, vacuum on, "
                      "cool, vacuum off")
    conn(t, "--former-port")
    g = t.add_argument_group(FORMING)
    add_options(t, ThermoformParams, groups={FORMING: g})
    g.add_argument("--no-stage", action="store_true", help="the clamp is lowered by hand (the thesis' handle)")
    t.set_defaults(func=cmd_thermoform)

    c = ds.add_parser("calibrate", help="the object's pose in the film frame from a depth scan (PLY, PCD, XYZ) "
                      "of the object and the frame's pyramid markers -> pose.json for hydrograph --pose-file")
    c.add_argument("scan", help="point cloud: PLY, PCD (ASCII) or XYZ")
    c.add_argument("--model", required=True, help="the object's model (the one given to fabsim hydrograph)")
    c.add_argument("--units", default="mm", choices=["mm", "cm", "m", "in"], help="units of the model file")
    c.add_argument("--scale", type=float, default=1.0, help="extra uniform scale of the model (as for hydrograph)")
    c.add_argument("--up", default=None, choices=list(UP_AXES),
                   help=f"{UP_HELP}, as for hydrograph: the model is checked standing so ({UP_DEFAULT_TEXT}; the "
                        "pose is measured in the model file's own frame)")
    c.add_argument("--base-cut", default=BASE_CUT_AUTO, metavar="auto|off|MM",
                   help=BASE_CUT_HELP.replace("{default}", BASE_CUT_AUTO).replace("%", "%%") + ", as for hydrograph")
    c.add_argument("--scan-units", default="mm", choices=["mm", "cm", "m", "in"], help="units of the scan (mm)")
    c.add_argument("--markers", help="markers JSON (the frame's pyramids in the film frame; default: the built-in "
                   "layout, see devices/PROTOCOL.md)")
    c.add_argument("--viewpoint", default="0,0,0", help="camera position in the scan's frame, or none (0,0,0)")
    c.add_argument("--voxel", type=float, default=1.5, help="scan voxel filter, mm (1.5)")
    c.add_argument("--out", default=None, help="output folder (default out/calibration)")
    c.add_argument("--quiet", action="store_true")
    c.set_defaults(func=cmd_calibrate)

    e = ds.add_parser("emulate", help="run the stage and bath emulators and print their ports (Ctrl-C ends)")
    e.add_argument("--time-scale", type=_seconds(*TIME_SCALE_RANGE, "a speed-up factor"), default=1.0,
                   help="emulated time runs this many times faster (1)")
    e.add_argument("--seconds", type=_seconds(0.0, EMULATE_SECONDS_MAX, "wall seconds"), default=None,
                   help="stop after this many wall seconds")
    e.set_defaults(func=cmd_emulate)


class _Session:
    """Opens the devices (or emulators) and closes everything at the end."""

    def __init__(self, args, stage=True, bath=True, bath_role="BATH", bath_temp=30.0, any_role=False):
        if args.time_scale is not None and args.time_scale != 1.0 and not args.emulate:
            # a real machine's waits (activation, heating) would be cut short
            raise InputError(None, f"--time-scale {args.time_scale:g} needs --emulate: real devices run in real time")
        scale = args.time_scale if args.time_scale is not None else (20.0 if args.emulate else 1.0)
        if not args.emulate and stage and not args.port:
            raise InputError(None, "give --port (the stage's serial port) or --emulate")
        self.clock = SimClock(scale)
        self.args = args
        self.want_stage, self.want_bath = stage, bath
        self.bath_role, self.bath_temp, self.any_role = bath_role, bath_temp, any_role
        self.emus = []
        self.stage = self.bath = None

    def __enter__(self):
        a = self.args
        try:
            sport, bport = a.port, a.bath_port
            if a.emulate:
                if self.want_stage:
                    g = GrblEmulator(clock=self.clock).start()
                    self.emus.append(g)
                    sport = g.port
                if self.want_bath:
                    b = BathEmulator(clock=self.clock, role=self.bath_role, t_initial=self.bath_temp,
                                     set_point=self.bath_temp).start()
                    self.emus.append(b)
                    bport = b.port
            if self.want_stage:
                self.stage = GrblStage(sport, baudrate=a.baud, timeout_s=a.timeout, clock=self.clock)
                self.stage.connect(banner_wait_s=0.05 if a.emulate else 2.0)
            if self.want_bath and bport:
                self.bath = BathController(bport, baudrate=a.baud, timeout_s=a.timeout, clock=self.clock)
                self.bath.connect()
                if self.bath.role != self.bath_role and not self.any_role:   # ports swapped: the bath's rod is no sheet heater
                    opt = "--former-port" if self.bath_role == "FORMER" else "--bath-port"
                    raise InputError(None, f"{opt} {bport}: that controller is ROLE={self.bath.role}, "
                                     f"not {self.bath_role}")
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, *exc):
        for d in (self.stage, self.bath):
            if d is not None:
                d.close()
        for e in self.emus:
            e.stop()


def _log_path(args, job: str) -> Path:
    """The job's log, checked before any device is opened: a bad --log is found now,
    not after the whole job ran."""
    path = Path(args.log) if args.log else Path("out/device") / f"{job}-{time.strftime('%Y%m%d-%H%M%S')}.jsonl"
    check_log_path(path)
    return path


def _run_job(job, args) -> int:
    """Run in a worker thread so Ctrl-C becomes a stop request (the job stops the machine)."""
    out = {}
    done = threading.Event()

    def work():
        try:
            out["result"] = job.run()
        except BaseException as exc:  # InputError from preflight, or a bug
            out["error"] = exc
        finally:
            done.set()

    # (an Event, not Thread.join: a join interrupted by Ctrl-C can leave the
    # thread looking finished in CPython 3.11)
    th = threading.Thread(target=work, name="device-job")
    th.start()
    interrupted = False
    while True:
        try:
            if done.wait(0.1):
                break
        except KeyboardInterrupt:
            interrupted = True
            job.stop.set()
    th.join()
    if "error" in out:
        raise out["error"]
    r = out["result"]
    if not args.quiet or not r.ok:
        # one line however it ended: what happened, what the safe stop did, where the log is
        safe = f"; safe stop: {'; '.join(r.safe_stop)}" if r.safe_stop else ""
        sys.stderr.write(f"fabsim: {r.job}: {r.status}: {' '.join(r.message.split())}{safe}; log {r.log_path}\n")
    if interrupted or r.status == "stopped":
        return 130
    return 0 if r.ok else EXIT_DEVICE_FAULT


def cmd_status(args) -> int:
    with _Session(args, bath=bool(args.bath_port) or args.emulate, any_role=True) as s:
        st = s.stage.query_status()
        info = {"grbl": s.stage.version, "state": st.state, "z_mm": st.z, "alarm": s.stage.alarm,
                "settings": {str(k): v for k, v in sorted(s.stage.settings.items())},
                "settings_problems": s.stage.settings_problems(MOTION_SETTINGS + HOMING_SETTINGS),
                "messages": list(s.stage.messages), "device_lines": s.stage.counts()}
        if s.bath is not None:
            info["bath"] = {"id": s.bath.ident, "role": s.bath.role, **s.bath.status()}
        print(json.dumps(json_ready(info), indent=2, allow_nan=False))
    return 0


def cmd_dip(args) -> int:
    over = option_values(DipParams, args)
    if args.from_report:
        params = dip_params_from_report(args.from_report, **over)
    else:
        if args.depth_mm is None:
            raise InputError(None, "give --depth (mm, from first contact; the simulation's dip.depth_mm) or "
                             "--from-report report.json")
        params = DipParams(**{k: v for k, v in over.items() if v is not None})
    params.validate()
    log = _log_path(args, "dip")
    with _Session(args, bath_temp=params.bath_temp_c) as s:
        job = DipJob(params, log, s.clock, s.stage, s.bath)
        job.preflight()   # (a refused plan is the only line on stderr)
        if s.bath is None and not args.quiet:
            sys.stderr.write("fabsim: warning: no --bath-port: the bath temperature is not checked\n")
        return _run_job(job, args)


def cmd_thermoform(args) -> int:
    params = inputs_from_args(ThermoformParams, args)
    params.validate()
    if not args.emulate and not args.bath_port:
        raise InputError(None, "give --former-port (the former's controller) or --emulate")
    log = _log_path(args, "thermoform")
    with _Session(args, stage=not args.no_stage, bath_role="FORMER", bath_temp=20.0) as s:
        job = ThermoformJob(params, log, s.clock, s.bath, s.stage)
        return _run_job(job, args)


def cmd_calibrate(args) -> int:
    if not (args.scale > 0 and math.isfinite(args.scale)):
        raise InputError(None, f"--scale must be > 0 (got {args.scale})")
    if not (args.voxel > 0 and math.isfinite(args.voxel)):
        raise InputError(None, f"--voxel must be > 0 (got {args.voxel})")
    view = _xyz(args.viewpoint)
    pyr = cal.load_markers(args.markers)
    pts = cal.load_scan(args.scan, units=args.scan_units)
    model = cal.load_model(args.model, units=args.units, scale=args.scale, up=args.up,
                           base_cut=parse_base_cut(args.base_cut))
    res = cal.calibrate(pts, model, pyr, voxel_mm=args.voxel, scan_name=args.scan, viewpoint=view)
    res["model_file"] = str(args.model)
    res["model_units"], res["model_scale"] = args.units, args.scale
    out = Path(args.out or "out/calibration")
    path = cal.write_calibration(res, out)
    if not args.quiet:
        r, u = res["residual"], res["uncertainty"]
        sys.stderr.write(f"fabsim: calibration: object RMS {r['object_rms_mm']:.2f} mm "
                         f"({100 * r['object_inlier_fraction']:.0f} % inliers), markers RMS "
                         f"{r['markers_rms_mm']:.2f} mm; centre ± {u['centre_std_norm_mm']:.2f} mm, rotation ± "
                         f"{u['rotation_std_deg']:.2f}°; {path}\n")
        for w in res["warnings"]:
            sys.stderr.write(f"fabsim: warning: {w}\n")
    return 0


def cmd_emulate(args) -> int:
    clock = SimClock(args.time_scale)
    g = GrblEmulator(clock=clock).start()
    b = BathEmulator(clock=clock, t_initial=30.0).start()
    f = BathEmulator(clock=clock, role="FORMER").start()
    print(json.dumps({"stage": g.port, "bath": b.port, "former": f.port}), flush=True)
    try:
        end = None if args.seconds is None else time.perf_counter() + args.seconds
        while end is None or time.perf_counter() < end:
            time.sleep(0.1)
    except KeyboardInterrupt:
        pass
    finally:
        for e in (g, b, f):
            e.stop()
    return 0
