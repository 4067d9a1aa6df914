"""Hostile serial devices and device options (issue 19: findings 5, 6, 7, device part).

The devices are the real emulators (devices/grbl_emulator.py, bath_emulator.py)
behind real pseudo-terminals, turned hostile with their fault hooks: `flood`
([MSG:] lines, stray `ok`s, an endless line, line noise), settings GRBL accepts
but no move can be planned with ($122=0), a `$$` listing without $122, a cable
pulled mid-job. The command line runs as a child process against them
(`--port /dev/pts/N`); bad input must give exit code 2 and ONE line naming the
option or the setting, write nothing in the working folder and leave no
temporary folder; a flood must stay bounded in memory and in the job log.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np
import pytest

from fabsim.devices.bath import BathController
from fabsim.devices.bath_emulator import BathEmulator
from fabsim.devices.common import DEVICE_LOG_KEEP, DeviceError, MAX_LINE_BYTES, SimClock
from fabsim.devices.grbl import GrblStage
from fabsim.devices.grbl_emulator import GrblEmulator
from fabsim.devices.jobs import DipJob, DipParams

from tests.app.cli.test_bad_input_matrix import check_one_error_line, listing, run_cli

MSG_FLOOD = b"[MSG:flood]\r\n"
STRAY_OK = b"ok\r\n"


# --------------------------------------------------------------------------- helpers

@pytest.fixture
def place(tmp_path, monkeypatch):
    """(working folder with a file of the user's, private TMPDIR), for fabsim in a
    child process or in this one (both work there)."""
    work, tmp = tmp_path / "w", tmp_path / "tmp"
    work.mkdir()
    tmp.mkdir()
    (work / "keep.txt").write_text("the user's file\n")
    monkeypatch.chdir(work)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    return work, tmp


def fabsim(args, place, timeout=90):
    work, tmp = place
    env = dict(os.environ, TMPDIR=str(tmp))
    return subprocess.run([sys.executable, "-m", "fabsim", "device", *map(str, args)], cwd=work, env=env,
                          capture_output=True, text=True, timeout=timeout)


def refused(args, place, names, problem=None, capfd=None) -> str:
    """Run `fabsim device ARGS` (in a child process, or with `capfd` in this one):
    one error line naming one of `names`, exit 2, the working folder as it was,
    the private TMPDIR empty."""
    work, tmp = place
    before = listing(work)
    if capfd is None:
        r = fabsim(args, place)
        rc, err = r.returncode, r.stderr
    else:
        rc, err = run_cli(["device", *map(str, args)], capfd)
    line = check_one_error_line(rc, err, [str(n) for n in names], problem)
    assert listing(work) == before, f"written: {sorted(listing(work) - before)}"
    assert (work / "keep.txt").read_text() == "the user's file\n"
    assert not list(tmp.iterdir()), f"left in TMPDIR: {list(tmp.iterdir())}"
    return line


@pytest.fixture
def emulators():
    """start(kind='grbl'|'bath', **kw) -> a started emulator on a fast clock, stopped at the end."""
    started = []

    def start(kind="grbl", scale=50.0, **kw):
        cls = GrblEmulator if kind == "grbl" else BathEmulator
        emu = cls(clock=SimClock(scale), **kw).start()
        started.append(emu)
        return emu

    yield start
    for e in started:
        e.stop()


@pytest.fixture
def stage(emulators):
    """A GrblStage connected to a fresh emulator (same clock), its events in stage.events."""
    made = []

    def connect(timeout_s=0.5, **kw):
        emu = emulators("grbl", **kw)
        events = []
        st = GrblStage(emu.port, clock=emu.clock, timeout_s=timeout_s, on_event=lambda k, d: events.append((k, d)))
        st.events = events
        st.connect(banner_wait_s=0.05)
        made.append(st)
        return emu, st

    yield connect
    for st in made:
        st.close()


def _until(pred, timeout=10.0):
    end = time.perf_counter() + timeout
    while not pred():
        assert time.perf_counter() < end, "condition never met"
        time.sleep(0.01)


# --------------------------------------------------------------------------- finding 6: options

# these ran forever: in a child process, so that a regression fails on the timeout
BAD_EMULATE = [
    (["emulate", "--time-scale", "0"], "--time-scale"),
    (["emulate", "--time-scale", "nan"], "--time-scale"),
    (["emulate", "--time-scale", "1e-300"], "--time-scale"),   # its waits overflow the wall clock
    (["emulate", "--time-scale", "inf"], "--time-scale"),
    (["emulate", "--seconds", "-1"], "--seconds"),
    (["emulate", "--seconds", "nan"], "--seconds"),
    (["dip", "--emulate", "--depth", "10", "--activation", "1e12"], "--activation"),
]

BAD_CONNECTION = [
    (["status", "--emulate", "--baud", "1e12"], "--baud"),
    (["status", "--emulate", "--baud", "1000000000000"], "--baud"),
    (["status", "--emulate", "--baud", "0"], "--baud"),
    (["status", "--emulate", "--baud", "fast"], "--baud"),
    (["status", "--emulate", "--timeout", "1e308"], "--timeout"),
    (["status", "--emulate", "--timeout", "0"], "--timeout"),
    (["status", "--emulate", "--time-scale", "1e9"], "--time-scale"),
    # a real machine's waits would be cut short
    (["status", "--port", "/dev/null", "--time-scale", "20"], "--time-scale"),
    (["dip", "--emulate", "--depth", "10", "--hold", "1e9"], "--hold"),
    (["dip", "--emulate", "--depth", "10", "--bath-temp", "1000"], "--bath-temp"),
    (["dip", "--emulate", "--depth", "10", "--start-z", "nan"], "--start-z"),
    (["thermoform", "--emulate", "--heat-time", "1e9"], "--heat-time"),
    (["thermoform", "--emulate", "--heater-temp", "1e6"], "--heater-temp"),
    (["thermoform", "--emulate", "--min-temp", "-5"], "--min-temp"),
    (["thermoform", "--emulate", "--up-z", "10"], "--up-z"),
    (["thermoform", "--emulate", "--work-z=-1e9"], "--work-z"),
    (["thermoform", "--emulate", "--lower-feed", "1e300"], "--lower-feed"),
]


@pytest.mark.parametrize("args,name", BAD_EMULATE, ids=[" ".join(a) for a, _ in BAD_EMULATE])
def test_bad_option_that_ran_forever(args, name, place):
    refused(args, place, [name])


@pytest.mark.parametrize("args,name", BAD_CONNECTION, ids=[" ".join(a) for a, _ in BAD_CONNECTION])
def test_bad_device_option(args, name, place, capfd):
    refused(args, place, [name], capfd=capfd)


def test_from_report_that_is_not_a_regular_file(place):
    refused(["dip", "--emulate", "--from-report", "/dev/zero"], place, ["/dev/zero"], "regular file")


# --------------------------------------------------------------------------- finding 6: settings

@pytest.mark.parametrize("n,value", [(122, 0), (112, 0), (132, 0), (112, -600), (25, 0), (122, 1e39)])
def test_dip_refuses_a_setting_no_move_can_be_planned_with(n, value, emulators, place, capfd):
    emu = emulators("grbl", settings={n: value})
    line = refused(["dip", "--port", emu.port, "--depth", "10", "--timeout", "1"], place, [f"${n}="], capfd=capfd)
    assert "must be >" in line


def test_thermoform_refuses_a_zero_acceleration(emulators, place, capfd):
    g = emulators("grbl", settings={122: 0})
    f = emulators("bath", role="FORMER")
    refused(["thermoform", "--port", g.port, "--former-port", f.port, "--timeout", "1"], place, ["$122=0"],
            capfd=capfd)


def test_swapped_bath_and_former_ports_are_refused(emulators, place, capfd):
    b = emulators("bath", role="BATH")
    refused(["thermoform", "--no-stage", "--former-port", b.port, "--timeout", "1"], place, ["--former-port"],
            "role=bath", capfd=capfd)


def test_missing_setting_is_refused_not_defaulted(emulators, place, capfd):
    emu = emulators("grbl", settings={122: None})
    line = refused(["dip", "--port", emu.port, "--depth", "10", "--timeout", "1"], place, ["$122"],
                   "did not report", capfd=capfd)
    assert "assumed limits" in line


def test_status_shows_what_is_wrong_with_the_settings(emulators, place):
    emu = emulators("grbl", settings={122: 0})
    r = fabsim(["status", "--port", emu.port, "--timeout", "1"], place)
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert info["settings"]["122"] == 0
    assert any("$122=0" in p for p in info["settings_problems"])


def test_dip_preflight_names_the_setting(stage, tmp_path):
    emu, st = stage(settings={122: 0})
    job = DipJob(DipParams(depth_mm=10), tmp_path / "dip.jsonl", emu.clock, st)
    with pytest.raises(DeviceError, match=r"\$122=0 \(z acceleration"):
        job.run()
    assert not list(tmp_path.iterdir())   # refused before the job log was opened


# --------------------------------------------------------------------------- finding 7: stray ok

def test_stray_ok_flood_is_refused(emulators, place):
    emu = emulators("grbl")
    emu.flood(STRAY_OK)
    refused(["dip", "--port", emu.port, "--depth", "10", "--timeout", "1"], place, ["answers to nothing"])


def test_ok_ahead_of_the_settings_listing_does_not_end_it(stage):
    """`$$` is answered by `$n=value` lines, then ok: a stray ok ahead of them
    must not end the listing empty (it used to give "settings": {})."""
    emu, st = stage()
    emu.answering = False            # the firmware holds `$$` unread for a moment
    got = {}
    reader = threading.Thread(target=lambda: got.update(settings=st.read_settings()))
    reader.start()
    _until(lambda: any(line == "$$" for _, line in list(st.sent)[-1:]))
    emu.inject(STRAY_OK)
    _until(lambda: st.stray_ok == 1)
    emu.answering = True
    reader.join(timeout=5)
    assert got["settings"][122] == 10.0 and len(got["settings"]) >= 30  # stock GRBL 1.1h: 10 mm/s²
    with pytest.raises(DeviceError, match="answers to nothing"):   # still: the answers were out of step
        st.check_in_step()


def test_stray_ok_after_the_banner_stops_every_command(stage):
    emu, st = stage()
    emu.inject(STRAY_OK)
    _until(lambda: st.stray_ok == 1)
    with pytest.raises(DeviceError, match="answers to nothing") as exc:
        st.move_z(-20, 300)
    assert exc.value.kind == "protocol"
    assert not any(line.startswith("G21") for _, line in st.sent)   # nothing went out


# --------------------------------------------------------------------------- finding 5: bounded

def test_message_flood_stays_bounded_and_is_said_once(stage):
    emu, st = stage()
    emu.flood(MSG_FLOOD)
    _until(lambda: st.messages.total > 3 * DEVICE_LOG_KEEP)
    emu.flood(None)
    assert len(st.messages) == DEVICE_LOG_KEEP
    assert st.messages.dropped == st.messages.total - DEVICE_LOG_KEEP
    kinds = [k for k, _ in st.events]
    # the boot message plus the flood, DEVICE_LOG_KEEP in all, then one word that more came
    assert kinds.count("message") == DEVICE_LOG_KEEP and kinds.count("flood") == 1
    assert st.query_status().state in ("Alarm", "Idle")   # the stage still works


def test_dip_under_a_message_flood_keeps_a_bounded_log(stage, tmp_path):
    emu, st = stage(scale=200.0, timeout_s=2.0)   # (a loaded machine reads the flood slower)
    emu.flood(MSG_FLOOD)
    log = tmp_path / "dip.jsonl"
    r = DipJob(DipParams(depth_mm=10, activation_s=1, hold_s=0.5), log, emu.clock, st).run()
    emu.flood(None)
    assert r.ok, r.message
    recs = [json.loads(x) for x in log.read_text().splitlines()]
    dev = [x for x in recs if x["event"] == "device"]
    assert sum(x["kind"] == "message" for x in dev) <= DEVICE_LOG_KEEP
    assert sum(x["kind"] == "flood" for x in dev) == 1
    assert DEVICE_LOG_KEEP < recs[-1]["device_lines"]["stage"]["messages"] <= st.messages.total


def test_endless_line_is_cut_once_and_the_command_times_out(stage):
    emu, st = stage()
    emu.flood(b"x" * 97)   # no line end, ever
    _until(lambda: emu.flooded * 97 > 20 * MAX_LINE_BYTES)
    with pytest.raises(DeviceError, match="malformed") as exc:
        st.send("G4 P0", timeout_s=0.3)
    assert exc.value.kind == "timeout"
    emu.flood(None)
    # one report per run without a line end (the G4's ok, cut into garbage, ended the
    # first), not one per kB: and each report is short
    assert st.malformed.total <= 2 and all(len(m) < 200 for m in st.malformed)


def test_endless_line_at_connect_is_one_line(emulators, place, capfd):
    emu = emulators("grbl")
    emu.answering = False
    emu.flood(b"\x00" * 50)
    refused(["status", "--port", emu.port, "--timeout", "0.5"], place, [emu.port], "malformed", capfd=capfd)


def test_line_noise_wrong_baud_is_one_line(emulators, place, capfd):
    emu = emulators("grbl")
    emu.answering = False
    emu.flood(np.random.default_rng(7).integers(0, 256, 300, dtype=np.uint8).tobytes())
    refused(["status", "--port", emu.port, "--timeout", "0.5"], place, [emu.port], "baud rate",
            capfd=capfd)


def test_bath_event_flood_stays_bounded(emulators):
    emu = emulators("bath", t_initial=30.0)
    ctl = BathController(emu.port, clock=emu.clock, timeout_s=0.5)
    try:
        ctl.connect()
        emu.flood(b"! WATCHDOG\r\nOK S T=99\r\n")   # events, and replies nobody asked for
        _until(lambda: ctl.events.total > 2 * DEVICE_LOG_KEEP)
        emu.flood(None)
        time.sleep(0.05)
        assert len(ctl.events) == DEVICE_LOG_KEEP and len(ctl.malformed) <= DEVICE_LOG_KEEP
        assert ctl.status()["T"] == pytest.approx(30.0, abs=1.0)   # its own reply, not a stray one
    finally:
        ctl.close()


# --------------------------------------------------------------------------- unplugged

def test_unplugged_mid_job_is_one_line_and_the_log_says_where(emulators, place):
    emu = emulators("grbl", scale=100.0)
    work, tmp = place
    log = work / "dip.jsonl"
    p = subprocess.Popen([sys.executable, "-m", "fabsim", "device", "dip", "--port", emu.port, "--depth", "10",
                          "--activation", "30", "--hold", "0", "--quiet", "--log", str(log)], cwd=work,
                         env=dict(os.environ, TMPDIR=str(tmp)), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    part = work / "dip.jsonl.partial"
    try:
        _until(lambda: part.exists() and '"wait activation"' in part.read_text(), timeout=30)
        threading.Thread(target=emu.vanish).start()
        _, err = p.communicate(timeout=30)
    finally:
        p.kill()
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert p.returncode == 3 and len(lines) == 1 and "Traceback" not in err, err
    assert "port lost during wait activation" in lines[0]
    recs = [json.loads(x) for x in log.read_text().splitlines()]
    fault = next(x for x in recs if x["event"] == "fault")
    assert fault["kind"] == "port_lost" and fault["step"] == "wait activation"
    assert recs[-1]["event"] == "end" and recs[-1]["status"] == "fault"
    assert not list(tmp.iterdir())


# --------------------------------------------------------------------------- wrong device, busy port

def test_grbl_0_9_is_refused(emulators, place, capfd):
    emu = emulators("grbl", version="0.9j")
    refused(["status", "--port", emu.port, "--timeout", "0.5"], place, ["0.9j"], "grbl 1.1", capfd=capfd)


def test_port_in_use_by_another_sender_is_one_line(stage, place, capfd):
    emu, st = stage()   # this one holds the port
    refused(["status", "--port", emu.port, "--timeout", "0.5"], place, [emu.port], "in use", capfd=capfd)
