"""Shared bits of the GUI tests."""


def earth_dome():
    from fabsim.resources import model_path

    return str(model_path("earth", "earth_north_dome.obj"))


COARSE = dict(max_area_mm2=16.0, pressure_steps=4, hold_steps=2, dpi=50, preview=False)
