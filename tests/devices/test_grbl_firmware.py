"""The GRBL driver against the emulator's GRBL 1.1h behaviours (issue 20), over
a pseudo-terminal: limit alarms lock GRBL until a reset, the pause after an
alarm line, stock acceleration and the safe stop, the 80-character line buffer,
stopping a stream at its first error, machine-frame moves, feed clamping,
startup lines, zero settings and what the connect logs."""
import time

import pytest
import serial

from fabsim.devices.common import DeviceError
from fabsim.devices.grbl import GrblStage, grbl_line, move_line
from fabsim.devices.grbl_emulator import GrblEmulator
from fabsim.devices.jobs import DipJob, DipParams


def moving_down(st, feed, z=-300.0):
    st.home()
    st.move_z(z, feed)
    time.sleep(0.03)                 # 3 s simulated: at cruise speed


def settle(pred, wall_s=1.0):
    """Wait for the emulator thread (the alarm's pause is 5 ms of wall time at scale 100)."""
    end = time.perf_counter() + wall_s
    while not pred() and time.perf_counter() < end:
        time.sleep(0.002)
    return pred()


def test_hard_limit_locks_until_reset_and_is_an_alarm_not_a_timeout(grbl):
    emu, st = grbl
    moving_down(st, 300)
    emu.trigger_limit()
    with pytest.raises(DeviceError) as exc:
        st.wait_idle(60)
    assert exc.value.kind == "alarm"
    assert "ALARM:1 Hard limit" in str(exc.value) and "re-home" in str(exc.value)
    assert "answers nothing until a soft reset" in str(exc.value)
    assert settle(lambda: emu.critical)                    # deaf: `?` is not answered
    n = len([x for x in emu.received if x[1] == "?"])
    with pytest.raises(DeviceError, match="ALARM:1"):      # refused at once, nothing sent
        st.query_status()
    with pytest.raises(DeviceError, match="ALARM:1"):
        st.send("G4 P0")
    assert len([x for x in emu.received if x[1] == "?"]) == n
    st.unlock()                                            # reset first, then $X
    assert [x for _, x in emu.received][-2:] == ["0x18", "$X"]
    assert any(m == "[MSG:Reset to continue]" for m in st.messages)
    assert st.query_status().state == "Idle" and "Pn:Z" in st.status.raw   # the switch is still closed


def test_soft_limit_line_is_never_answered_and_locks(grbl):
    emu, st = grbl
    st.home()
    st.move_z(-450, 300, wait=False)                       # beyond $132 = 400
    with pytest.raises(DeviceError) as exc:
        st.wait_idle(10)
    assert exc.value.kind == "alarm" and "ALARM:2 Soft limit" in str(exc.value)
    assert settle(lambda: emu.critical) and emu.z == pytest.approx(-1.0)   # nothing moved
    st.unlock()
    assert st.query_status().state == "Idle"


def test_soft_limit_while_moving_brakes_first_and_keeps_the_position(grbl):
    emu, st = grbl
    moving_down(st, 300)
    st.send("G53 G1 Z-450 F300", wait=False)               # queued beyond $132 while moving
    with pytest.raises(DeviceError, match="ALARM:2 Soft limit"):
        st.wait_idle(30)
    assert settle(lambda: emu.critical)
    hold = [s for s in emu.history if s.kind == "hold"]
    assert len(hold) == 1 and emu.z == pytest.approx(hold[0].state(1e9)[0])   # stopped where the hold ended
    t_alarm = next(t for t, e in emu.events if e == "ALARM:2")
    assert t_alarm >= hold[0].t0 + hold[0].duration - 1e-9


def test_reset_mid_motion_raises_alarm3_and_the_banner_comes_after_the_pause(grbl, clock):
    emu, st = grbl
    moving_down(st, 300)
    assert st.soft_reset() == 3
    t_alarm = next(t for t, e in emu.events if e == "ALARM:3")
    t_boot = next(t for t, e in emu.events if e == "boot" and t > t_alarm)
    assert t_boot - t_alarm >= 0.5                         # report.c: 500 ms after any alarm line


@pytest.mark.parametrize("feed", [300.0, 500.0])
def test_safe_stop_at_stock_acceleration_keeps_the_position(grbl, feed):
    emu, st = grbl
    assert st.settings[122] == 10.0 and st.settings[112] == 500.0     # GRBL 1.1h defaults
    moving_down(st, feed)
    did = st.stop_motion()
    assert did[0].startswith("feed hold (Hold:0") and did[1] == "soft reset confirmed (banner)"
    assert emu.alarm is None and emu.state == "Idle" and not emu.moving()


def test_stream_stops_at_the_first_error(grbl):
    emu, st = grbl
    st.home()
    lines = [f"G90 G1 Z{-2 - i * 0.5:.3f} F300" for i in range(51)]
    lines[10] = "G90 G2 Z-5 F300"                          # error:20
    with pytest.raises(DeviceError, match=r"line 11 of 51 'G90 G2 Z-5 F300' -> error:20"):
        st.stream(lines)
    sent = [ln for _, ln in emu.received if ln.startswith("G90")]
    assert len(sent) < 20                                  # a few in flight, not the other 40
    assert settle(lambda: "!" in [x for _, x in emu.received])   # held
    assert st.query_status().state == "Hold"


def test_line_buffer_80(grbl):
    emu, st = grbl
    st.home()
    assert grbl_line("g1 Z-1 (a comment) ; more") == "G1Z-1"
    with pytest.raises(ValueError, match="line buffer holds 79"):
        st.send("G4 P" + "0" * 80)
    st.send("G4 P0 (" + "x" * 90 + ")")                    # long, but the comment is dropped
    st.close()
    with serial.Serial(emu.port, 115200, timeout=0.5) as raw:   # the firmware's own answer
        raw.write(b"G4 P" + b"0" * 80 + b"\n")
        assert raw.readline().strip() == b"error:11"


def test_moves_are_in_machine_coordinates_with_a_work_offset(grbl):
    emu, st = grbl
    st.home()
    st.send("G92 Z5")                                      # work Z 5 at machine Z -1
    assert emu.wco == pytest.approx(-6.0)
    st.move_z(-3, 300)
    s = st.wait_idle(30)
    assert s.z == pytest.approx(-3.0) and s.wpos[2] == pytest.approx(3.0)
    assert move_line(-3, 300).startswith("G21 G90 G53 G1")


def test_feeds_above_max_rate_are_clamped_and_said(grbl, clock, tmp_path):
    emu, st = grbl
    job = DipJob(DipParams(depth_mm=10.0, approach_feed_mm_min=600.0, raise_feed_mm_min=450.0), tmp_path / "l.jsonl",
                 clock, st)
    plan = job.plan()
    assert plan["commands"][0].endswith("F500.0") and plan["commands"][2].endswith("F450.0")
    assert len(plan["warnings"]) == 1 and "600 mm/min is above the stage's max rate $112 = 500" in plan["warnings"][0]


def test_startup_lines_are_not_malformed_and_run_after_reset(grbl):
    emu, st = grbl
    st.home()
    st.send("$N0=G21 G90")
    st.send("$N")
    assert st.startup_lines == {0: "G21G90", 1: ""}
    st.soft_reset()
    st.query_status()
    assert ("startup_line", {"line": "G21G90", "answer": "ok"}) in st.events
    assert len(st.malformed) == 0


def test_zero_and_negative_settings_follow_the_firmware(clock):
    with GrblEmulator(clock=clock, settings={122: 0, 25: 0}) as emu:
        st = GrblStage(emu.port, clock=clock, timeout_s=0.5)
        st.connect(banner_wait_s=0.05)
        with pytest.raises(DeviceError, match="error:4"):
            st.send("$122=-1")                            # settings.c: negative refused
        st.send("$H", wait=False)                          # $25=0: the seek never reaches the switch
        time.sleep(0.02)
        assert st.query_status().state == "Home"
        assert st.soft_reset() == 6                        # homing reset
        st.unlock()
        st.move_z(-10, 300, wait=False)                    # $122=0: the planner never speeds up
        time.sleep(0.02)
        s = st.query_status()
        assert s.state == "Run" and s.z == pytest.approx(emu.z)
        st.close()


def test_connect_messages_reach_the_job_log_and_a_moving_controller_is_not_reset(clock):
    with GrblEmulator(clock=clock) as emu:
        st = GrblStage(emu.port, clock=clock, timeout_s=0.5)
        st.connect(banner_wait_s=0.05)
        got = []
        st.listen(lambda k, d: got.append((k, d)))
        assert any(k == "banner" and d["during"] == "connect" for k, d in got)
        assert any(d.get("line") == "[MSG:'$H'|'$X' to unlock]" for _, d in got)
        st.home()
        st.move_z(-300, 300)
        st.close()
        resets = [x for _, x in emu.received].count("0x18")
        again = GrblStage(emu.port, clock=clock, timeout_s=0.5)   # no banner now: GRBL is running
        with pytest.raises(DeviceError, match="already running"):
            again.connect(banner_wait_s=0.02)
        assert emu.moving() and [x for _, x in emu.received].count("0x18") == resets
        again.close()
