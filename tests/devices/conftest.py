"""Fixtures: emulators behind real pseudo-terminals, on a fast simulated clock."""
import pytest

from fabsim.devices.bath import BathController
from fabsim.devices.bath_emulator import BathEmulator
from fabsim.devices.common import SimClock
from fabsim.devices.grbl import GrblStage
from fabsim.devices.grbl_emulator import GrblEmulator

SCALE = 100.0   # simulated seconds per wall second


@pytest.fixture
def clock(request):
    return SimClock(getattr(request, "param", SCALE))


@pytest.fixture
def grbl(clock):
    emu = GrblEmulator(clock=clock).start()
    events = []
    stage = GrblStage(emu.port, clock=clock, timeout_s=0.5, on_event=lambda k, d: events.append((k, d)))
    stage.connect(banner_wait_s=0.05)
    stage.events = events
    yield emu, stage
    stage.close()
    emu.stop()


@pytest.fixture
def bath(clock):
    emu = BathEmulator(clock=clock, t_initial=30.0, set_point=30.0).start()
    ctl = BathController(emu.port, clock=clock, timeout_s=0.5)
    ctl.connect()
    yield emu, ctl
    ctl.close()
    emu.stop()
