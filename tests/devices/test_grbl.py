"""The GRBL driver against the emulator over a pseudo-terminal."""
import os
import time

import pytest

from fabsim.devices.common import DeviceError
from fabsim.devices.grbl import ALARM_CODES, ERROR_CODES, alarm_message, error_message, parse_status


def test_banner_settings_status(grbl):
    emu, st = grbl
    assert os.path.exists(emu.port) and emu.port.startswith("/dev/pts/")
    assert st.version == "1.1h"
    assert st.settings[122] == 10.0 and st.settings[132] == 400.0 and st.settings[22] == 1
    assert st.status.state == "Alarm"           # homing required at power-up
    assert any("'$H'|'$X' to unlock" in m for m in st.messages)


def test_parse_status_fields():
    s = parse_status("<Hold:1|MPos:1.000,2.000,-3.500|Bf:14,120|FS:300,0|Pn:Z|WCO:0.000,0.000,1.000>")
    assert (s.state, s.substate, s.z, s.wpos[2], s.feed_mm_min, s.buffer, s.pins) == (
        "Hold", 1, -3.5, -4.5, 300.0, (14, 120), "Z")
    for bad in ("<Idle|MPos:0,0>x", "<Flying|MPos:0,0,0>", "<Idle|MPos:a,b,c>", "<Idle|FS:0,0>"):
        with pytest.raises(ValueError):
            parse_status(bad)


def test_error_and_alarm_tables():
    assert len(ERROR_CODES) == 36 and len(ALARM_CODES) == 10   # doc/csv/alarm_codes_en_US.csv: 1..10
    assert error_message(9).startswith("error:9 G-code lock")
    assert "Hard limit" in alarm_message(1) and "Re-homing" in alarm_message(3)
    assert "Unknown" in error_message(99)


def test_locked_until_homed_then_home_move_and_errors(grbl, clock):
    emu, st = grbl
    with pytest.raises(DeviceError, match="error:9 G-code lock"):
        st.move_z(-10, 300)
    s = st.home()
    assert s.state == "Idle" and s.z == pytest.approx(-1.0)
    with pytest.raises(DeviceError, match="error:20 Unsupported command"):
        st.send("G2 Z-5")
    with pytest.raises(DeviceError, match="error:22 Undefined feed rate"):
        st.send("G1 Z-5")
    with pytest.raises(DeviceError, match="error:3 Invalid statement"):
        st.send("$Q")
    st.move_z(-31.0, 480.0)                      # 30 mm at 8 mm/s
    s = st.wait_idle(30)
    assert s.z == pytest.approx(-31.0)
    seg = emu.history[-1]
    assert (seg.z0, seg.z1, seg.v) == (-1.0, -31.0, 8.0)
    assert seg.duration == pytest.approx(30 / 8 + 8.0 / 10.0)   # cruise + one ramp time (a = 10 mm/s²)


def test_jog_and_travel_limits(grbl):
    emu, st = grbl
    st.home()
    st.jog(-5, 600)
    assert st.wait_idle(10).z == pytest.approx(-6.0)
    with pytest.raises(DeviceError, match="error:15 Travel exceeded"):
        st.jog(+50, 600)                         # above the home switch
    st.move_z(-450, 600, wait=False)             # beyond $132: soft-limit alarm, never answered
    with pytest.raises(DeviceError, match="ALARM:2 Soft limit"):
        st.wait_idle(10)
    assert emu.state == "Alarm"
    st.unlock()
    assert st.query_status().state == "Idle"


def test_feed_hold_resume_and_reset(grbl, clock):
    emu, st = grbl
    st.home()
    st.move_z(-201.0, 600.0)
    time.sleep(0.05)                             # 5 s simulated: under way
    st.feed_hold()
    states = set()
    for _ in range(40):
        s = st.query_status()
        states.add(f"{s.state}:{s.substate}")
        if s.state == "Hold" and s.substate == 0:
            break
        time.sleep(0.002)
    assert "Hold:0" in states
    z_hold = s.z
    time.sleep(0.03)
    assert st.query_status().z == pytest.approx(z_hold)   # stays put while held
    st.resume()
    assert st.wait_idle(60).z == pytest.approx(-201.0)
    # soft reset while moving: ALARM:3 (position lost)
    st.move_z(-100.0, 600.0)
    time.sleep(0.03)
    st.soft_reset()
    assert st.alarm == 3 and emu.alarm == 3 and not emu.moving()
    # after a completed feed hold a reset keeps the position: no alarm
    st.home()
    st.move_z(-100.0, 600.0)
    time.sleep(0.03)
    did = st.stop_motion()
    assert did[0].startswith("feed hold (Hold:0") and did[1] == "soft reset confirmed (banner)"
    assert emu.state == "Idle" and emu.alarm is None and not emu.moving()


@pytest.mark.parametrize("mode", ["count", "sync"])
def test_streaming_many_lines(clock, mode):
    from fabsim.devices.grbl import GrblStage
    from fabsim.devices.grbl_emulator import GrblEmulator

    with GrblEmulator(clock=clock) as emu:
        st = GrblStage(emu.port, clock=clock, timeout_s=2.0, streaming=mode)
        st.connect(banner_wait_s=0.05)
        st.home()
        lines = [f"G90 G1 Z{-2 - (i % 7) * 0.5:.3f} F3000" for i in range(60)]
        st.stream(lines)
        st.wait_idle(60)
        got = [ln for _, ln in emu.received if ln.startswith("G90 G1")]
        assert got == lines and emu.rx_overflow == 0
        st.close()


def test_no_answer_times_out(grbl):
    emu, st = grbl
    st.home()
    emu.hang(realtime=False)
    t = time.perf_counter()
    with pytest.raises(DeviceError, match="no answer to 'G4 P0.1' within 0.5 s"):
        st.send("G4 P0.1")
    assert time.perf_counter() - t < 1.0
    with pytest.raises(DeviceError, match="no status report"):
        st.query_status()


def test_malformed_lines_are_reported_not_fatal(grbl):
    emu, st = grbl
    emu.inject(b"<Idle|MPos:0.0\r\n\x00\xff\xfe\r\nokk\r\nGrbl 9\r\n<Idle|MPos:1,2,3|Zz:1>\r\n")
    emu.malformed_every = 3
    st.home()
    for _ in range(10):
        st.query_status()
    st.move_z(-5, 600)
    st.wait_idle(10)
    assert len(st.malformed) >= 5
    kinds = [k for k, _ in st.events]
    assert "malformed" in kinds
    assert st.query_status().z == pytest.approx(-5.0)


def test_port_vanishes(grbl):
    emu, st = grbl
    st.home()
    st.move_z(-150, 600)
    time.sleep(0.03)
    emu.vanish()
    with pytest.raises(DeviceError, match="port lost"):
        st.wait_idle(60)
    assert st.port_lost
    assert not emu.moving() and emu.state == "Off"


def test_hard_limit_alarm(grbl):
    emu, st = grbl
    st.home()
    st.move_z(-150, 600)
    time.sleep(0.03)
    emu.trigger_limit()
    with pytest.raises(DeviceError, match="ALARM:1 Hard limit"):
        st.wait_idle(60)
    assert not emu.moving()
