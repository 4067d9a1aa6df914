"""The hydrographics pipeline end to end (Stokes film, §3.3; pixel particles,
§3.3.6): the thesis' accuracy set-ups (a 120x120x10 mm plate dipped at 30°,
the Ø80 mm sphere north pole first) at a coarse printer resolution, and bad input."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
import trimesh

from fabsim import _core
from fabsim.resources import model_path
from fabsim.app.cli.main import main as cli_main
from fabsim.sim.errors import InputError
from fabsim.sim.hydrographics.inputs import HydrographInputs
from fabsim.sim.hydrographics.pipeline import hydrograph, run_hydrograph
from fabsim.sim.hydrographics.pixel_map import LANDED

DPI = 25  # ~1 mm pixels: 8k..60k particles, a few seconds per run

REPORT_KEYS = {"pipeline", "version", "inputs", "timings_s", "mesh", "operators", "error", "warnings", "ok",
               "steps", "film_model", "particles", "stretch", "coverage", "theta", "dip"}


@pytest.fixture(scope="module")
def plate_path(tmp_path_factory):
    p = tmp_path_factory.mktemp("hydro") / "plate.stl"
    trimesh.creation.box((120.0, 120.0, 10.0)).export(p)
    return p


@pytest.fixture(scope="module")
def plate_run(plate_path):
    return hydrograph(HydrographInputs(model_path=str(plate_path), pose=(30, 0, 0, 0, 0, 0), dpi=DPI,
                                       film_model="stokes", preview=False))


@pytest.fixture(scope="module")
def sphere_run():
    return hydrograph(HydrographInputs(model_path=str(model_path("earth", "earth_sphere.obj")), scale=40.0,
                                       pose=(180, 0, 0, 0, 0, 0), dpi=DPI, film_model="stokes", preview=False))


def _on_surface_distance(res):
    landed = res.status == LANDED
    bvh = _core.MeshBVH(res.mold.vertices, res.mold.faces)
    d = np.asarray(bvh.closest_points(res.landed_point[landed])[0])
    return landed, d


def test_plate_particles_land_on_the_surface_and_phi_is_monotone(plate_run):
    res = plate_run
    landed, d = _on_surface_distance(res)
    assert landed.sum() > 10000
    assert d.max() < 1e-6
    rep = res.report.data
    assert rep["particles"]["lost"] == 0
    # the bottom face (outward normal tilted 30° from straight down) is met first;
    # along the film's y axis its landing points advance monotonically up the face
    pt = res.landed_point
    c = res.shape[1] // 2
    col = pt[:, c]
    ok = landed[:, c]
    rot = np.radians(30.0)
    n_bottom = np.array([0.0, math.sin(rot), -math.cos(rot)])
    u_axis = np.array([0.0, math.cos(rot), math.sin(rot)])  # in-face direction up the slope
    # points on the bottom face: n·x minimal
    proj = col[ok] @ n_bottom
    on_bottom = proj > proj.max() - 1e-6
    s = col[ok][on_bottom] @ u_axis
    assert len(s) > 50
    assert np.all(np.diff(s) > 0), "φ must be monotone along the film's y on the bottom face"
    # near-isometric on the flat bottom face (thesis: the plate stretches little)
    ds = np.diff(s) / res.pixel_mm
    assert 0.5 < np.median(ds) < 2.0


def test_phi_is_continuous(plate_run, sphere_run):
    """Neighbouring pixels land close to each other where the surface is smooth
    and goes under first: the sphere's lower half, the plate's bottom face away
    from its corners. Elsewhere there are genuine seams (film from opposite
    sides meeting over the last part to go under) and strong shear round the
    plate's corners."""
    for res, name in ((plate_run, "plate"), (sphere_run, "sphere")):
        landed = res.status == LANDED
        pt = np.nan_to_num(res.landed_point, nan=1e9)
        z_half = 0.5 * (res.mold.bounds[0, 2] + res.mold.bounds[1, 2])
        low = landed & (pt[..., 2] < z_half)
        if name == "plate":
            low &= np.abs(pt[..., 0]) < 45.0
        for a, b in ((np.s_[:, 1:], np.s_[:, :-1]), (np.s_[1:, :], np.s_[:-1, :])):
            both = low[a] & low[b]
            jump = np.linalg.norm(pt[a] - pt[b], axis=2)[both]
            assert both.sum() > 1000
            assert jump.max() < 5 * res.pixel_mm, (name, jump.max())
            assert np.median(jump) < 1.5 * res.pixel_mm


def test_sphere_north_pole_first(sphere_run):
    res = sphere_run
    landed, d = _on_surface_distance(res)
    assert d.max() < 1e-6
    rep = res.report.data
    assert REPORT_KEYS <= set(rep)
    assert rep["particles"]["landed"] == int(landed.sum())
    assert rep["coverage"]["fraction"] > 0.95
    assert rep["error"]["laplace_relative_residual_max"] < 1e-10
    assert "viscous_sheet" in rep["operators"]["left_out"]
    assert rep["theta"]["max_deg"] > 170 and rep["theta"]["first_bounded_depth_mm"] > 70
    assert any("θ exceeded" in w for w in rep["warnings"])
    # the film centre lands at the bottom (north) pole; polar angle from the pole
    # grows monotonically with the distance from the film centre along the x axis
    centre = 0.5 * (res.mold.bounds[0] + res.mold.bounds[1])
    r_mid = res.shape[0] // 2
    row = res.landed_point[r_mid]
    ok = landed[r_mid]
    cols = np.flatnonzero(ok)
    x = (cols + 0.5) * res.pixel_mm + res.origin_xy[0]
    v = row[ok] - centre
    polar = np.arccos(np.clip(-v[:, 2] / np.linalg.norm(v, axis=1), -1, 1))
    right = x > 0.5 * res.pixel_mm
    # the northern half (polar < 90°): the map is smooth and monotone there
    sel = right & (polar < np.radians(90))
    order = np.argsort(x[sel])
    assert np.all(np.diff(polar[sel][order]) > 0)
    assert np.degrees(polar[np.argmin(np.abs(x))]) < 3.0
    # eq 3.1 at the pole is 0: the film there lands where it lies (vertical projection)
    near = sel & (polar < np.radians(20))
    assert np.allclose(np.hypot(v[near, 0], v[near, 1]), np.abs(x[near] - centre[0]), atol=0.5 * res.pixel_mm + 0.3)
    # the texture is read: the pattern is not blank where particles landed
    img = res.pattern_rgb[::-1]  # back to core row order
    assert img[landed].std() > 10


def test_outputs_and_report(tmp_path):
    out = tmp_path / "sphere"
    rep = run_hydrograph(HydrographInputs(model_path=str(model_path("earth", "earth_sphere.obj")), scale=40.0,
                                          pose=(180, 0, 0, 0, 0, 0), dpi=10, depth_step_mm=2.0, preview=False), out)
    data = json.loads((out / "report.json").read_text())
    assert data["ok"] is True and REPORT_KEYS <= set(data)
    assert data["timings_s"]["total"] > 0 and "stokes_solve" in data["timings_s"]
    from PIL import Image

    with Image.open(out / "pattern.png") as im:
        assert im.size == (round(210 / 2.54), round(297 / 2.54))
        assert abs(im.info["dpi"][0] - 10) < 0.01
    assert rep["pipeline"] == "hydrograph"


def test_bad_input(tmp_path, plate_path):
    with pytest.raises(InputError, match="not found"):
        hydrograph(HydrographInputs(model_path=str(tmp_path / "missing.obj"), dpi=DPI))
    with pytest.raises(InputError, match="--pose"):
        hydrograph(HydrographInputs(model_path=str(plate_path), pose=(0, float("nan"), 0, 0, 0, 0)))
    with pytest.raises(InputError, match="dip-speed"):
        hydrograph(HydrographInputs(model_path=str(plate_path), dip_speed_mm_s=float("nan")))
    with pytest.raises(InputError, match="larger than the film"):
        hydrograph(HydrographInputs(model_path=str(plate_path), film_size_mm=(100, 100)))
    with pytest.raises(InputError, match="outside the film"):
        hydrograph(HydrographInputs(model_path=str(plate_path), pose=(0, 0, 0, 60, 0, 0)))
    with pytest.raises(InputError, match="above the water"):
        hydrograph(HydrographInputs(model_path=str(plate_path), pose=(0, 0, 0, 0, 0, -5)))
    with pytest.raises(InputError, match="--film-model must be one of"):
        hydrograph(HydrographInputs(model_path=str(plate_path), film_model="elastic"))
    bad = tmp_path / "nan.obj"
    bad.write_text("v 0 0 0\nv 1 0 0\nv 0 nan 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n")
    with pytest.raises(InputError, match="NaN"):
        hydrograph(HydrographInputs(model_path=str(bad)))


def test_cli_bad_input_writes_nothing(tmp_path, capsys):
    out = tmp_path / "o"
    rc = cli_main(["hydrograph", str(tmp_path / "missing.stl"), "--out", str(out), "--quiet"])
    assert rc == 2 and not out.exists()
    assert "missing.stl" in capsys.readouterr().err
    rc = cli_main(["hydrograph", str(tmp_path / "missing.stl"), "--pose", "1,2,3", "--out", str(out)])
    assert rc == 2 and not out.exists()
