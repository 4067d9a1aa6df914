"""Shared bits of the GUI tests."""


def earth_dome():
    from fabsim.resources import model_path

    return str(model_path("earth", "earth_north_dome.obj"))


COARSE = dict(max_area_mm2=16.0, pressure_steps=4, hold_steps=2, dpi=50, preview=False)


def wait_for_run(qtbot, window, timeout=300000):
    """Wait until the window's pipeline run has ended, and assert it said nothing (no error dialog text)."""
    qtbot.waitUntil(lambda: not window.is_running(), timeout=timeout)
    qtbot.wait(50)
    assert not window.messages, window.messages
