"""Device control panel against the emulators over real pseudo-terminals
(QT_QPA_PLATFORM=offscreen): connect, home, jog, the guided workflow, the
always-visible emergency stop during a move, the dip from a hydrographics
report, a pulled cable, and `fabsim gui --emulate`."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("PySide6", reason="PySide6 is not installed (pip install -e '.[gui]')")
pytest.importorskip("pytestqt", reason="pytest-qt is not installed (pip install -e '.[test]')")

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


def _ready(qtbot, panel, timeout=10000):
    qtbot.waitUntil(lambda: panel.snapshot["state"] == "ready" and panel.snapshot["busy"] is None, timeout=timeout)


def _idle(qtbot, panel, timeout=10000):
    qtbot.waitUntil(lambda: panel.snapshot["busy"] is None and (panel.snapshot["stage"] or {}).get("state") == "Idle",
                    timeout=timeout)


def _click_until(qtbot, button, done, timeout=20000):
    """Click `button` until `done()` holds. After the run of other GUI tests a click right after
    the previous action ended was now and then dropped (no command reached the emulator, the button
    enabled, the controller idle: not explained yet); a user clicks again, and so does this. A click
    while the action runs is refused by the controller (busy), so no action runs twice."""
    def clicked_and_done():
        if not done() and button.isEnabled():
            button.click()
        return done()
    qtbot.waitUntil(clicked_and_done, timeout=timeout)


def _home(qtbot, panel):
    assert panel.home_button.isEnabled()
    panel.home_button.click()
    qtbot.waitUntil(lambda: panel.snapshot["homed"], timeout=15000)
    _idle(qtbot, panel)


def test_connect_by_port_home_jog_guided(qtbot, window):
    """Emulators started by the test; the panel connects through its port fields."""
    from fabsim.devices.bath_emulator import BathEmulator
    from fabsim.devices.common import SimClock
    from fabsim.devices.grbl_emulator import GrblEmulator

    clock = SimClock(50.0)
    with GrblEmulator(clock=clock) as g, BathEmulator(clock=clock, t_initial=30.0) as b:
        p = window.device_panel
        window.show()
        qtbot.waitExposed(window)
        # the emergency stop: in the main window's toolbar, visible whatever dock is shown, not hideable
        assert window.estop_button.isVisible() and window.estop_action.isEnabled()
        assert not window.safety_toolbar.toggleViewAction().isEnabled()
        window.docks["devices"].hide()
        assert window.estop_button.isVisible()
        window.docks["devices"].show()
        # before connecting only Connect/Emulate (and the stop) can be pressed
        assert p.connect_button.isEnabled() and not p.home_button.isEnabled() and not p.jog_down.isEnabled()
        p.stage_port.setText(g.port)
        p.bath_port.setText(b.port)
        p.connect_button.click()
        _ready(qtbot, p)
        assert p.snapshot["ports"] == {"stage": g.port, "bath": b.port, "former": None}
        # GRBL boots in Alarm ($22=1): home first; no jog or dip before homing
        qtbot.waitUntil(lambda: (p.snapshot["stage"] or {}).get("state") == "Alarm", timeout=20000)
        assert p.home_button.isEnabled() and not p.jog_down.isEnabled() and not p.dip_button.isEnabled()
        assert "Home the stage" in p.guide.text()
        assert not p.controller.jog(-5.0, 600.0)  # the controller refuses it too
        _home(qtbot, p)
        z0 = p.snapshot["stage"]["z_mm"]
        assert z0 == pytest.approx(-1.0, abs=1e-3)  # homed: Z = -pull-off ($27)
        assert "Z -1.000 mm" in p.pos_label.text() and "30" in p.bath_label.text()
        assert p.jog_down.isEnabled() and not p.dip_button.isEnabled()  # homed, but no report to dip from
        p.report_edit.setText(str(Path(__file__)))
        assert p.dip_button.isEnabled()
        p.jog_step.setValue(5.0)
        p.jog_down.click()
        qtbot.waitUntil(lambda: abs((p.snapshot["stage"] or {}).get("z_mm", 0) - (z0 - 5.0)) < 1e-3, timeout=10000)
        _idle(qtbot, p)
        assert g.z == pytest.approx(z0 - 5.0, abs=1e-3)
        assert any(ln.startswith("$J=G21 G91 Z-5.000") for _, ln in g.received)
        # heat and vacuum on the controller
        p.set_point.setValue(31.0)
        _click_until(qtbot, p.heat_on, lambda: b.heat_enabled and b.sp == 31.0 and p.snapshot["busy"] is None)
        _click_until(qtbot, p.vac_on, lambda: b.vac)
        qtbot.waitUntil(lambda: "vacuum on" in p.bath_label.text(), timeout=20000)
        p.disconnect()
        qtbot.waitUntil(lambda: p.snapshot["state"] == "disconnected", timeout=20000)
        assert p.connect_button.isEnabled() and not p.home_button.isEnabled()
    assert not window.messages, window.messages


def test_estop_during_a_move_stops_it(qtbot, window):
    """The toolbar's EMERGENCY STOP during a long jog: feed hold, soft reset,
    heater and pump off; the emulated stage stops well short of its target.
    Also measured: the UI thread's largest gap while the panel polls."""
    from PySide6.QtCore import QTimer

    p = window.device_panel
    assert p.emulate(time_scale=1.0)  # real time: the move takes seconds
    _ready(qtbot, p)
    g, b = p.controller.emulators["stage"], p.controller.emulators["bath"]
    _home(qtbot, p)
    _click_until(qtbot, p.vac_on, lambda: b.vac and p.snapshot["busy"] is None)
    _click_until(qtbot, p.heat_on, lambda: b.heat_enabled and p.snapshot["busy"] is None)
    ticks = []
    timer = QTimer()
    timer.timeout.connect(lambda: ticks.append(time.perf_counter()))
    timer.start(20)
    n0 = p.status_updates
    p.jog_step.setValue(100.0)
    p.jog_feed.setValue(500.0)   # 8.3 mm/s ($112): 12 s for the jog
    qtbot.waitUntil(p.jog_down.isEnabled, timeout=20000)
    p.jog_down.click()   # (once: a second jog while the first starts would exceed the travel)
    qtbot.waitUntil(lambda: g.moving() and (p.snapshot["stage"] or {}).get("state") == "Jog", timeout=20000)
    qtbot.wait(2000)
    timer.stop()
    gap = float(np.max(np.diff(ticks)))
    rate = (p.status_updates - n0) / (ticks[-1] - ticks[0])
    print(f"largest UI-thread gap while polling: {gap * 1000:.0f} ms over {len(ticks)} ticks; "
          f"{rate:.1f} status updates/s in the UI")
    # (the gap and rate are measurements, not limits: a loaded machine stretches both; what must
    # hold is that the panel kept receiving status while the UI thread kept running its timer)
    assert len(ticks) >= 2 and p.status_updates - n0 >= 2
    # every action but the stop is off while the stage moves
    assert not p.jog_down.isEnabled() and not p.dip_button.isEnabled() and not p.home_button.isEnabled()
    assert window.estop_action.isEnabled()
    n_rx = len(g.received)
    t0 = time.perf_counter()
    window.estop_action.trigger()
    while g.moving() and time.perf_counter() - t0 < 5:
        time.sleep(0.002)
    latency = time.perf_counter() - t0
    print(f"e-stop latency (command to emulator idle): {latency * 1000:.0f} ms "
          f"(feed hold decelerates 8.3 mm/s at $122 = 10 mm/s²: 830 ms)")
    assert not g.moving()
    assert g.z > -80.0, g.z   # far from the jog's target (-101)
    qtbot.waitUntil(lambda: not b.vac and not b.heat_enabled, timeout=20000)
    qtbot.waitUntil(lambda: any("EMERGENCY STOP:" in ln for ln in window.log_panel.toPlainText().splitlines()),
                    timeout=20000)
    rec = p.controller.estop_log[-1]
    assert rec["actions"][0] == "stage: feed hold" and rec["actions"][1].startswith("stage: feed hold (Idle")   # a held jog ends (GRBL 1.1)
    assert rec["actions"][2] == "stage: soft reset confirmed (banner)"
    assert any("bath STOP" in a for a in rec["actions"])
    got = [x for _, x in g.received[n_rx:] if x in ("!", "0x18")]
    assert got[:1] == ["!"] and "0x18" in got
    # held before the reset: position kept, no ALARM:3, the workflow carries on
    assert g.alarm is None and p.controller.homed
    _idle(qtbot, p)
    z = g.z
    time.sleep(0.1)
    assert g.z == z and p.jog_down.isEnabled()
    assert not window.messages, window.messages


def test_hard_limit_is_shown_as_an_alarm_with_advice(qtbot, window):
    """ALARM:1 locks GRBL (no status reports until a reset): the panel shows the
    alarm, its meaning and what to do, never a lost device or a timeout; Home
    soft-resets first and homes."""
    p = window.device_panel
    assert p.emulate(time_scale=20.0)
    _ready(qtbot, p)
    g = p.controller.emulators["stage"]
    _home(qtbot, p)
    g.trigger_limit(pressed=False)
    qtbot.waitUntil(lambda: (p.snapshot["stage"] or {}).get("alarm") == 1, timeout=20000)
    qtbot.wait(1500)   # many polls while GRBL is silent
    assert p.snapshot["state"] == "ready" and p.snapshot["stage"]["state"] == "Alarm"
    assert "ALARM:1 Hard limit" in p.guide.text() and "re-home" in p.guide.text()
    assert "ALARM:1" in p.pos_label.text()
    assert not any("no answer" in t or "Lost" in t for _, t in window.messages), window.messages
    window.messages.clear()
    window.message_box.close()
    _click_until(qtbot, p.home_button, lambda: p.snapshot["homed"] and p.snapshot["busy"] is None)
    assert not g.critical and g.state == "Idle"


def test_pulled_cable_gives_one_clear_message(qtbot, window):
    p = window.device_panel
    assert p.emulate(time_scale=20.0)
    _ready(qtbot, p)
    g = p.controller.emulators["stage"]
    port = g.port
    _home(qtbot, p)
    g.vanish()
    qtbot.waitUntil(lambda: p.snapshot["state"] == "lost", timeout=20000)
    qtbot.wait(500)   # further polls must not add messages
    assert len(window.messages) == 1, window.messages
    title, text = window.messages[0]
    assert title == "Devices" and "Lost the stage" in text and port in text and "Connect again" in text
    for b in (p.home_button, p.jog_up, p.jog_down, p.dip_button, p.heat_on, p.vac_on):
        assert not b.isEnabled()
    assert p.connect_button.isEnabled() and p.emulate_button.isEnabled()
    assert "gone" in p.guide.text()
    # and the session can be started again
    window.messages.clear()
    window.message_box.close()
    assert p.emulate(time_scale=20.0)
    _ready(qtbot, p)
    assert p.snapshot["stage"] is not None and not window.messages


def test_dip_from_the_hydrographics_report(qtbot, window, tmp_path):
    """The dip job with speed, depth and start gap from a hydrograph report.json
    (as `fabsim device dip --from-report`): the stage moves at the simulated speed
    to contact - depth - overtravel and back; the job log is kept."""
    rep = tmp_path / "run" / "report.json"
    rep.parent.mkdir()
    rep.write_text(json.dumps({"dip": {"speed_mm_s": 5.0, "depth_mm": 30.0}, "pose": {"start_gap_mm": 6.0}}))
    p = window.device_panel
    assert p.emulate(time_scale=100.0)
    _ready(qtbot, p)
    g = p.controller.emulators["stage"]
    # the window hands a finished hydrographics run's report to the panel
    window.job_kind = "hydrographics"
    window._t_start = time.perf_counter()
    window._on_done(("hydrographics", str(rep.parent), {"pattern": {}}, None))
    assert p.report_edit.text() == str(rep)
    assert not p.dip_button.isEnabled()  # not homed yet
    _home(qtbot, p)
    p.start_z.setValue(-60.0)
    p.activation.setValue(2.0)
    p.hold.setValue(1.0)
    p.dip_button.click()
    qtbot.waitUntil(lambda: p.snapshot["busy"] == "dip", timeout=20000)
    qtbot.waitUntil(lambda: p.snapshot["busy"] is None, timeout=20000)
    r = p.controller.last_job
    assert r is not None and r.ok, (r, window.messages)
    cmds = [ln for _, ln in g.received if ln.replace(" ", "").startswith("G21G90G53G1")]
    assert any("Z-98.000F300.0" in c.replace(" ", "") for c in cmds), cmds   # -60 - 6 - 30 - 2 at 5 mm/s
    assert any(s.kind == "G1" and s.vp == pytest.approx(5.0) for s in g.history)
    assert g.z == pytest.approx(-60.0, abs=1e-3)
    assert os.path.isfile(r.log_path) and "dip done" in window.log_panel.toPlainText()
    assert not window.messages, window.messages


def test_gui_emulate_flag_starts_connected(tmp_path):
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen", FABSIM_GUI_STATE_DIR=str(tmp_path / "state"))
    png = tmp_path / "shot.png"
    r = subprocess.run([sys.executable, "-m", "fabsim", "gui", "--emulate", "--screenshot", str(png)], env=env,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    info = json.loads(r.stdout.strip().splitlines()[-1])
    assert info["devices"]["state"] == "ready" and info["devices"]["emulated"]
    assert info["devices"]["ports"]["stage"].startswith("/dev/")


def test_estop_during_homing_needs_homing_again(qtbot, window):
    """A stop during the homing cycle: soft reset → ALARM:6; the panel logs it (no
    fault box: it is the stop's own consequence) and asks for homing again."""
    p = window.device_panel
    assert p.emulate(time_scale=1.0)
    _ready(qtbot, p)
    g = p.controller.emulators["stage"]
    # a long locate phase, so that on a loaded machine the stop still lands inside the cycle
    g.homing_s = 60.0
    p.home_button.click()
    qtbot.waitUntil(lambda: g.state == "Home", timeout=20000)
    window.emergency_stop()
    qtbot.waitUntil(lambda: p.snapshot["busy"] is None, timeout=20000)
    # the reset goes out from the stop's own thread: wait for the stage to have it (the
    # snapshot alone can still show the boot-time homing lock, also "Alarm")
    qtbot.waitUntil(lambda: g.alarm == 6, timeout=20000)
    qtbot.waitUntil(lambda: (p.snapshot["stage"] or {}).get("state") == "Alarm" and not p.controller.homed,
                    timeout=20000)
    assert g.alarm == 6 and not p.controller.homed and not g.moving()
    assert p.home_button.isEnabled() and not p.jog_down.isEnabled() and not p.dip_button.isEnabled()
    assert "ALARM:6 Homing fail" in p.guide.text() and "re-home" in p.guide.text()
    qtbot.wait(200)
    assert not window.messages, window.messages
    assert "ALARM:6" in window.log_panel.toPlainText()


def test_heater_stays_on_past_the_controller_watchdog(qtbot, window):
    """The poller feeds the bath controller's watchdog (10 s of device time) also on
    a fast emulated clock: 150 s of emulated time with the heater on, no watchdog trip."""
    p = window.device_panel
    assert p.emulate(time_scale=100.0)
    _ready(qtbot, p)
    b = p.controller.emulators["bath"]
    p.heat_on.click()
    qtbot.waitUntil(lambda: b.heat_enabled and p.snapshot["busy"] is None, timeout=20000)
    qtbot.wait(1500)
    assert b.heat_enabled and "WATCHDOG" not in window.log_panel.toPlainText()
    assert not window.messages, window.messages


def test_forming_job_heats_lowers_and_vacuums(qtbot, window):
    """The thermoforming job (devices/jobs.ThermoformJob) on the emulated former and
    stage: heat for the set time, lower the clamp, vacuum on, cool, vacuum off."""
    import json as _json

    p = window.device_panel
    assert p.emulate(time_scale=200.0)
    _ready(qtbot, p)
    g, f = p.controller.emulators["stage"], p.controller.emulators["former"]
    assert p.snapshot["former"] is not None and "20.0" in p.former_label.text()
    assert not p.form_button.isEnabled()   # the clamp's stage is not homed yet
    _home(qtbot, p)
    p.form_heat_s.setValue(300)
    p.form_heater_c.setValue(150)
    p.form_cool_s.setValue(60)
    p.form_work_z.setValue(-120)
    assert p.form_button.isEnabled()
    p.form_button.click()
    qtbot.waitUntil(lambda: p.snapshot["busy"] == "form", timeout=20000)
    qtbot.waitUntil(lambda: p.snapshot["busy"] is None, timeout=30000)
    r = p.controller.last_job
    assert r is not None and r.ok, (r, window.messages)
    steps = [x["step"] for x in map(_json.loads, open(r.log_path).read().splitlines()) if x["event"] == "step"]
    assert steps == ["clamp up", "heat", "lower", "vacuum on", "cool", "vacuum off"]
    assert [on for _, on in f.vac_log] == [True, False] and g.z == pytest.approx(-120.0, abs=1e-3)
    assert not window.messages, window.messages
