"""The bath / former controller driver against its emulator (devices/PROTOCOL.md)."""
import json
import time

import pytest

from fabsim.devices.bath import parse_fields
from fabsim.devices.common import DeviceError, json_ready


def test_identify_status_and_commands(bath):
    emu, ctl = bath
    assert ctl.ident == "fabsim-bath 1" and ctl.role == "BATH"
    st = ctl.status()
    assert st["T"] == pytest.approx(30.0, abs=0.1) and st["FAULT"] == "NONE"
    ctl.set_point(31.5)
    ctl.heater(True)
    ctl.vacuum(True)
    st = ctl.status()
    assert (st["SP"], st["EN"], st["VAC"]) == (31.5, 1.0, 1.0)
    ctl.stop()
    st = ctl.status()
    assert (st["EN"], st["VAC"], st["HEAT"]) == (0.0, 0.0, 0.0)
    with pytest.raises(DeviceError, match="ERR 3 value out of range"):
        ctl.set_point(900)
    with pytest.raises(DeviceError, match="ERR 1 unknown command"):
        ctl.command("FLY 1")
    with pytest.raises(DeviceError, match="ERR 2 bad number"):
        ctl.command("SP warm")


def test_heating_timer_and_thermal_model(clock):
    from fabsim.devices.bath import BathController
    from fabsim.devices.bath_emulator import BathEmulator

    with BathEmulator(clock=clock, role="FORMER") as emu:
        ctl = BathController(emu.port, clock=clock, timeout_s=0.5)
        ctl.connect()
        ctl.set_point(150)
        ctl.timer(60)                       # 60 s simulated = 0.6 s wall
        t_end = time.perf_counter() + 1.5
        while "! TIMER DONE" not in ctl.events and time.perf_counter() < t_end:
            ctl.status()                    # also feeds the watchdog
            time.sleep(0.02)
        assert "! TIMER DONE" in ctl.events
        st = ctl.status()
        assert st["TIMER"] == 0 and st["HEAT"] == 0
        assert 60.0 < st["T"] < 150.0       # 1 °C/s with losses from 20 °C
        ctl.close()


def test_watchdog_switches_outputs_off(bath):
    emu, ctl = bath
    ctl.heater(True)
    ctl.vacuum(True)
    time.sleep(0.12)                        # 12 s simulated without a command (WD 10 s)
    end = time.perf_counter() + 1.0
    while (emu.vac or emu.heat_enabled) and time.perf_counter() < end:
        time.sleep(0.01)
    assert not emu.vac and not emu.heat_enabled
    assert "! WATCHDOG" in ctl.events


def test_sensor_fault_refuses_heat(bath):
    emu, ctl = bath
    emu.sensor_fault()
    with pytest.raises(DeviceError, match="ERR 4 sensor fault"):
        ctl.heater(True)
    assert ctl.status()["FAULT"] == "SENSOR"


def test_malformed_and_timeout_and_vanish(bath):
    emu, ctl = bath
    emu.malformed_every = 2
    for _ in range(6):
        assert ctl.status()["T"] > 0
    assert len(ctl.malformed) >= 4
    emu.malformed_every = 0
    emu.hang()
    with pytest.raises(DeviceError, match="no answer to 'S\\?' within 0.5 s"):
        ctl.status()
    emu.vanish()
    with pytest.raises(DeviceError, match="port lost"):
        for _ in range(20):
            ctl.status()
            time.sleep(0.01)


def test_no_sensor_reading_is_none_never_nan(bath):
    """The firmware prints T=nan with its sensor open: the driver gives None and
    the status JSON carries null (json.dumps would write the invalid NaN)."""
    emu, ctl = bath
    emu.sensor_fault()
    st = ctl.status()
    assert st["T"] is None and st["FAULT"] == "SENSOR"
    assert '"T": null' in json.dumps(json_ready(st), allow_nan=False)
    assert parse_fields("T=inf SP=30") == {"T": None, "SP": 30.0}
    assert "! SENSOR" in ctl.events and ctl.fault_event == "! SENSOR"
    with pytest.raises(DeviceError, match="'! SENSOR'"):
        ctl.check_events()
