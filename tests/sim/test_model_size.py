"""Size and units (issue 17 part 4): the error that gives the --scale that fits, --fit,
and the warning when a model's size suggests other units."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh

from fabsim.sim.errors import InputError
from fabsim.sim.hydrographics.film import FilmFrame
from fabsim.sim.hydrographics.placement import FILM_MARGIN_MM, check_on_film
from fabsim.sim.model_io import WORK_AREA_MARGIN_MM, load_mold

WORK = 110.0
USABLE = WORK - WORK_AREA_MARGIN_MM


def _box(tmp_path, size, name="box.stl") -> str:
    """A closed box of `size` (x, y, z) file units, as STL."""
    path = tmp_path / name
    trimesh.creation.box(size).export(str(path))
    return str(path)


def test_too_large_names_the_scale_that_fits_and_the_scale_does_fit(tmp_path):
    path = _box(tmp_path, (300.0, 150.0, 40.0))
    with pytest.raises(InputError) as e:
        load_mold(path, work_area_mm=WORK)
    msg = str(e.value)
    assert "larger than the work area" in msg and "--scale 0.36 fits (or --fit)" in msg
    m = load_mold(path, work_area_mm=WORK, scale=0.36)
    assert np.ptp(m.vertices[:, 0]) == pytest.approx(108.0)


def test_fit_gives_the_largest_extent_that_fits(tmp_path):
    path = _box(tmp_path, (300.0, 150.0, 40.0))
    m = load_mold(path, work_area_mm=WORK, fit_mm=(USABLE, USABLE))
    ext = np.ptp(m.vertices, axis=0)
    assert ext[0] == pytest.approx(USABLE, rel=1e-6) and ext[1] == pytest.approx(USABLE / 2, rel=1e-6)
    assert ext[2] == pytest.approx(40.0 * USABLE / 300.0, rel=1e-6) and m.vertices[:, 2].min() == 0.0
    # an offset leaves less room on its side: the footprint still touches the work square's edge
    m = load_mold(path, work_area_mm=WORK, offset_mm=(10.0, 0.0), fit_mm=(USABLE, USABLE))
    assert np.ptp(m.vertices[:, 0]) == pytest.approx(USABLE - 20.0, rel=1e-6)
    assert m.vertices[:, 0].max() == pytest.approx(USABLE / 2, rel=1e-6)
    # a small model grows to fit too
    small = load_mold(_box(tmp_path, (20.0, 10.0, 5.0), "small.stl"), fit_mm=(USABLE, USABLE))
    assert np.ptp(small.vertices[:, 0]) == pytest.approx(USABLE, rel=1e-6)
    assert any("--fit scaled the model by" in n for n in small.notes)


def test_units_warning_on_a_0_06_unit_model(tmp_path):
    path = _box(tmp_path, (0.06, 0.03, 0.02))
    with pytest.raises(InputError) as e:  # 0.06 mm: refused, saying what --units m gives
        load_mold(path)
    assert "--units m makes it 60 mm" in str(e.value)
    m = load_mold(path, fit_mm=(USABLE, USABLE))
    assert any("probably metres" in w and "--units m makes it 60 mm" in w for w in m.warnings)
    ok = load_mold(path, units="m")
    assert not any("units" in w for w in ok.warnings)
    assert np.ptp(ok.vertices[:, 0]) == pytest.approx(60.0)


def test_units_warning_over_2000_mm_and_not_when_scaled_by_the_user(tmp_path):
    path = _box(tmp_path, (60000.0, 30000.0, 20000.0))
    with pytest.raises(InputError) as e:
        load_mold(path)
    assert "probably micrometres or a unit slip" in str(e.value) and "--units" not in str(e.value).split(";")[0]
    m = load_mold(path, fit_mm=(USABLE, USABLE))
    assert any("--scale 0.001 makes it 60 mm" in w for w in m.warnings)
    assert not load_mold(path, scale=0.001).warnings


def test_film_check_names_the_scale_that_fits(tmp_path):
    m = load_mold(_box(tmp_path, (300.0, 100.0, 40.0)), work_area_mm=1e9)
    frame = FilmFrame(width_mm=210.0, height_mm=297.0)
    with pytest.raises(InputError) as e:
        check_on_film(m, frame, 400.0, "model.stl", scale=1.0)
    k = (210.0 - 2 * FILM_MARGIN_MM) / 300.0
    assert f"--scale {np.floor(k * 1000) / 1000:.4g} fits" in str(e.value)


def test_fit_and_no_simplify_are_options_of_both_commands():
    from fabsim.app.cli.main import build_parser

    for cmd in ("thermoform", "hydrograph"):
        args = build_parser().parse_args([cmd, "m.obj", "--fit", "--no-simplify", "--out", "d"])
        assert args.fit is True and args.simplify is False
        args = build_parser().parse_args([cmd, "m.obj", "--out", "d"])
        assert args.fit is False and args.simplify is True


def test_hydrograph_fit_fills_the_film(tmp_path):
    from fabsim.sim.hydrographics.inputs import HydrographInputs
    from fabsim.sim.hydrographics.placement import pose_model

    path = _box(tmp_path, (600.0, 200.0, 100.0))
    frame = FilmFrame(width_mm=210.0, height_mm=297.0)
    mold, _ = pose_model(HydrographInputs(model_path=path, fit=True), frame)
    ext = np.ptp(mold.vertices, axis=0)
    assert ext[0] == pytest.approx(210.0 - 2 * FILM_MARGIN_MM, rel=1e-6)
    assert ext[1] == pytest.approx(ext[0] / 3, rel=1e-6)
