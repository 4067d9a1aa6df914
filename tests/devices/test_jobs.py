"""Dip and thermoform jobs against the emulators: the dip's commanded depth
profile, every fault (port lost, alarm, no answer, temperature, stop, malformed
lines) and the job log."""
import json
import threading
import time

import numpy as np
import pytest

from fabsim.devices.jobs import DipJob, DipParams, ThermoformJob, ThermoformParams, dip_depth_profile, dip_params_from_report
from fabsim.sim.errors import InputError

FAST = dict(activation_s=20.0, hold_s=5.0, poll_s=0.5)


def read_log(path):
    lines = open(path).read().splitlines()
    return [json.loads(ln) for ln in lines]


def contact_time(emu, z_contact):
    """First time the simulated stage crosses z_contact going down."""
    seg = next(s for s in emu.history if s.kind == "G1" and s.z1 < z_contact < s.z0)
    ts = np.linspace(seg.t0, seg.t0 + seg.duration, 40001)
    zs = np.array([seg.state(t)[0] for t in ts])
    return float(np.interp(-z_contact, -zs, ts)), seg


def test_dip_reproduces_simulated_depth_profile(grbl, bath, clock, tmp_path):
    emu, st = grbl
    bemu, bc = bath
    # the simulation's report (fabsim hydrograph report.json: dip + pose)
    rep = tmp_path / "report.json"
    rep.write_text(json.dumps({"dip": {"speed_mm_s": 5.0, "depth_mm": 42.0, "dt_s": 0.1, "depth_step_mm": 0.5},
                               "pose": {"start_gap_mm": 6.0}}))
    p = dip_params_from_report(rep, start_z_mm=-80.0, **FAST)
    assert (p.speed_mm_s, p.depth_mm, p.start_gap_mm) == (5.0, 42.0, 6.0)
    log = tmp_path / "dip.jsonl"
    r = DipJob(p, log, clock, st, bc).run()
    assert r.ok, r.message
    # the issued dip command: G1 at 300 mm/min to contact - depth - overtravel
    cmds = [ln for _, ln in st.sent if ln.startswith("G21 G90 G53 G1")]
    assert cmds[1] == f"G21 G90 G53 G1 Z{-80 - 6 - 42 - 2:.3f} F300.0"
    # the stage's simulated motion, as immersion depth after first contact,
    # against the simulation's d(t) = v_d t at its own time steps
    tc, seg = contact_time(emu, p.contact_z)
    t_sim = np.arange(0.0, p.depth_mm / p.speed_mm_s + 1e-9, 0.1)
    depth = np.array([p.contact_z - emu.z_at(tc + t) for t in t_sim])
    assert np.abs(depth - p.speed_mm_s * t_sim).max() < 1e-3
    assert seg.vp == pytest.approx(5.0)
    # and the planner's prediction agrees
    tp, dp = dip_depth_profile(p, st.setting(122))
    assert np.abs(dp - p.speed_mm_s * tp).max() < 1e-6
    # log: JSON lines, every step, stage states during the dip, kept under the final name
    recs = read_log(log)
    steps = [x["step"] for x in recs if x["event"] == "step"]
    assert steps == ["home", "go to start height", "check bath temperature", "wait activation", "dip", "hold",
                     "raise"]
    assert recs[-1]["event"] == "end" and recs[-1]["status"] == "done"
    assert any(x["event"] == "stage" and x["state"] == "Run" for x in recs)
    assert not (tmp_path / "dip.jsonl.partial").exists()
    # timing: the activation wait lasted 20 simulated seconds
    t_act = [x["t_s"] for x in recs if x["event"] == "step"]
    assert t_act[4] - t_act[3] == pytest.approx(20.0, abs=3.0)


def test_dip_checks_inputs_before_writing(grbl, clock, tmp_path):
    emu, st = grbl
    log = tmp_path / "x" / "dip.jsonl"
    with pytest.raises(InputError, match="needs 1.25 mm to reach 5 mm/s"):
        DipJob(DipParams(depth_mm=30, start_gap_mm=0.1), log, clock, st).run()
    with pytest.raises(InputError, match="travels 0..-400 mm"):
        DipJob(DipParams(depth_mm=390, start_z_mm=-50), log, clock, st).run()
    with pytest.raises(InputError, match="outside the dipping motor's 0-10 mm/s"):
        DipJob(DipParams(depth_mm=30, speed_mm_s=12), log, clock, st)
    assert not log.parent.exists() or not any(log.parent.iterdir())


def run_dip_with_fault(grbl, bath, clock, tmp_path, fault, when="dip", **kw):
    """Start a dip in a thread, inject `fault()` once the job reaches step `when`."""
    emu, st = grbl
    bemu, bc = bath
    p = DipParams(depth_mm=60.0, start_z_mm=-60.0, **FAST, **kw)
    log = tmp_path / "dip.jsonl"
    job = DipJob(p, log, clock, st, bc)
    out = {}
    th = threading.Thread(target=lambda: out.setdefault("r", job.run()))
    th.start()
    t_end = time.perf_counter() + 5
    while job.step != when and time.perf_counter() < t_end:
        time.sleep(0.002)
    assert job.step == when
    time.sleep(0.03)                      # 3 s simulated into the step
    partial = (tmp_path / "dip.jsonl.partial").read_text()
    assert '"step": "%s"' % when in partial   # the log is on disk as the job goes
    fault(job)
    th.join(10)
    assert not th.is_alive()
    r = out["r"]
    recs = read_log(log)                  # always kept, complete JSON lines
    assert recs[-1]["event"] == "end" and recs[-1]["status"] == r.status
    return r, recs, emu


def test_fault_port_lost_mid_dip(grbl, bath, clock, tmp_path):
    r, recs, emu = run_dip_with_fault(grbl, bath, clock, tmp_path, lambda job: grbl[0].vanish())
    assert r.status == "fault" and r.fault_kind == "port_lost"
    assert "port lost during dip" in r.message and "could not be told to stop" in r.message
    assert not emu.moving() and emu.state == "Off"          # USB-powered board: stopped with its power
    z = emu.z
    time.sleep(0.05)
    assert emu.z == z
    assert any(x["event"] == "device" and x["kind"] == "port_lost" for x in recs)


def test_fault_port_lost_board_keeps_power_is_said(grbl, bath, clock, tmp_path):
    r, recs, emu = run_dip_with_fault(grbl, bath, clock, tmp_path, lambda job: grbl[0].vanish(keep_power=True))
    assert r.fault_kind == "port_lost"
    assert "one with its own supply may not" in r.message
    assert any("feed hold and reset not possible" in a for a in r.safe_stop)


def test_fault_no_answer_stops_with_hold_then_reset(grbl, bath, clock, tmp_path):
    r, recs, emu = run_dip_with_fault(grbl, bath, clock, tmp_path, lambda job: grbl[0].hang(realtime=True))
    assert r.fault_kind == "timeout" and "no status report" in r.message
    got = [x for _, x in emu.received if x in ("!", "0x18")]
    assert got[-2:] == ["!", "0x18"]                         # feed hold first, then soft reset
    assert not emu.moving()
    assert emu.state in ("Idle", "Alarm")


def test_fault_firmware_fully_hung_is_said(grbl, bath, clock, tmp_path):
    """A controller that ignores even real-time characters cannot be stopped
    over serial: the job says so instead of claiming a safe stop."""
    r, recs, emu = run_dip_with_fault(grbl, bath, clock, tmp_path, lambda job: grbl[0].hang(realtime=False))
    assert r.fault_kind == "timeout"
    assert "did not confirm that it stopped" in r.message
    assert any("soft reset failed" in a for a in r.safe_stop)


def test_fault_alarm_mid_dip(grbl, bath, clock, tmp_path):
    """A hard limit mid-dip ends as an alarm with its advice, not a timeout; the
    safe stop only resets (GRBL takes nothing else) and the reset is confirmed."""
    r, recs, emu = run_dip_with_fault(grbl, bath, clock, tmp_path, lambda job: grbl[0].trigger_limit())
    assert r.fault_kind == "alarm" and "ALARM:1 Hard limit" in r.message and "re-home" in r.message
    assert r.safe_stop[0] == "stage: soft reset confirmed (banner)"
    assert not emu.moving() and not emu.critical
    assert any(x["event"] == "device" and x.get("kind") == "alarm" and x["code"] == 1 for x in recs)


def test_bath_reboot_mid_wait_faults_the_job(grbl, bath, clock, tmp_path):
    """A controller that rebooted (outputs off) mid-job stops the job and the stage."""
    r, recs, emu = run_dip_with_fault(grbl, bath, clock, tmp_path,
                                      lambda job: bath[0].inject(b"! BOOT fabsim-bath 1 ROLE=BATH\r\n"),
                                      when="wait activation")
    assert r.fault_kind == "bath" and "'! BOOT fabsim-bath 1 ROLE=BATH'" in r.message
    assert any("bath STOP" in a for a in r.safe_stop)
    assert not any(s.v == 5.0 for s in emu.history)           # never dipped


def test_connect_lines_are_in_the_job_log(grbl, bath, clock, tmp_path):
    r, recs, emu = run_dip_with_fault(grbl, bath, clock, tmp_path, lambda job: job.stop.set())
    early = [x for x in recs if x["event"] == "device" and x.get("during") == "connect"]
    assert any(x["kind"] == "banner" for x in early)


def test_stop_pressed_mid_dip(grbl, bath, clock, tmp_path):
    r, recs, emu = run_dip_with_fault(grbl, bath, clock, tmp_path, lambda job: job.stop.set())
    assert r.status == "stopped" and "stop pressed during dip" in r.message
    assert r.safe_stop[0].startswith("stage: feed hold (Hold:0") and r.safe_stop[1] == (
        "stage: soft reset confirmed (banner)")
    assert not emu.moving() and emu.alarm is None            # held before the reset: position kept
    assert not bath[0].vac and not bath[0].heat_enabled


def test_bath_temperature_out_of_range(grbl, bath, clock, tmp_path):
    bath[0].force_temperature(24.0)
    r, recs, emu = run_dip_with_fault(grbl, bath, clock, tmp_path, lambda job: None, when="go to start height")
    assert r.fault_kind == "temperature" and "bath at 24.0 °C, outside 30 ± 2 °C" in r.message
    assert not any(s.v == 5.0 for s in emu.history)           # never dipped
    assert not emu.moving()


def test_bath_cools_during_activation_wait(grbl, bath, clock, tmp_path):
    r, recs, emu = run_dip_with_fault(grbl, bath, clock, tmp_path, lambda job: bath[0].force_temperature(35.0),
                                      when="wait activation")
    assert r.fault_kind == "temperature" and "35.0 °C" in r.message
    assert not any(s.v == 5.0 for s in emu.history)


def test_malformed_lines_during_dip_are_logged_not_fatal(grbl, bath, clock, tmp_path):
    grbl[0].malformed_every = 7
    bath[0].malformed_every = 3
    r, recs, emu = run_dip_with_fault(grbl, bath, clock, tmp_path, lambda job: None)
    assert r.ok, r.message
    bad = [x for x in recs if x["event"] == "device" and x["kind"] == "malformed"]
    assert len(bad) >= 4 and any(x.get("device") == "bath" for x in bad)


@pytest.mark.parametrize("clock", [200.0], indirect=True)
def test_thermoform_sequence(grbl, clock, tmp_path):
    from fabsim.devices.bath import BathController
    from fabsim.devices.bath_emulator import BathEmulator

    emu, st = grbl
    with BathEmulator(clock=clock, role="FORMER") as fem:
        fc = BathController(fem.port, clock=clock, timeout_s=0.5)
        fc.connect()
        p = ThermoformParams(heat_s=300.0, heater_c=150.0, min_sheet_c=120.0, cool_s=60.0, poll_s=2.0)
        r = ThermoformJob(p, tmp_path / "tf.jsonl", clock, fc, st).run()
        assert r.ok, r.message
        recs = read_log(tmp_path / "tf.jsonl")
        steps = {x["step"]: x["t_s"] for x in recs if x["event"] == "step"}
        assert list(steps) == ["home", "clamp up", "heat", "lower", "vacuum on", "cool", "vacuum off"]
        assert steps["lower"] - steps["heat"] == pytest.approx(300.0, abs=10.0)   # (wall jitter x 200)
        assert steps["vacuum off"] - steps["cool"] == pytest.approx(60.0, abs=8.0)
        assert [on for _, on in fem.vac_log] == [True, False]
        assert emu.z == pytest.approx(-120.0)
        fc.close()


def test_thermoform_former_lost_while_heating(grbl, clock, tmp_path):
    from fabsim.devices.bath import BathController
    from fabsim.devices.bath_emulator import BathEmulator

    emu, st = grbl
    with BathEmulator(clock=clock, role="FORMER") as fem:
        fc = BathController(fem.port, clock=clock, timeout_s=0.3)
        fc.connect()
        job = ThermoformJob(ThermoformParams(heat_s=300.0, poll_s=2.0), tmp_path / "tf.jsonl", clock, fc, st)
        out = {}
        th = threading.Thread(target=lambda: out.setdefault("r", job.run()))
        th.start()
        while job.step != "heat":
            time.sleep(0.005)
        time.sleep(0.2)
        fem.vanish()
        th.join(10)
        r = out["r"]
        assert r.fault_kind in ("port_lost", "timeout") and "during heat" in r.message
        assert any("watchdog" in a for a in r.safe_stop)
        end = time.perf_counter() + 1.0     # the firmware watchdog (10 s) switches the heater off
        while (fem.heat_enabled or fem.timer_end is not None) and time.perf_counter() < end:
            time.sleep(0.01)
        assert not fem.heat_enabled and fem.timer_end is None
        assert read_log(tmp_path / "tf.jsonl")[-1]["event"] == "end"
        fc.close()
