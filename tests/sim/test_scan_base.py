"""Scans as they come: an open, ragged base is cut flat and capped (--base-cut), small
holes elsewhere are filled, large ones refused (issue 17 part 2). References are
constructed: a 60 mm sphere whose bottom faces below a jagged height of 0..1.1 mm
are removed, spheres with a hole punched in their side, and linear fields that a
plane cut must carry over exactly."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import trimesh
from PIL import Image
from scipy.spatial import cKDTree

from fabsim.sim import base_cut, model_io
from fabsim.sim.errors import InputError
from fabsim.sim.hydrographics.hydrograph_report import record_model_warnings
from fabsim.sim.hydrographics.inputs import HydrographInputs
from fabsim.sim.hydrographics.pipeline import hydrograph
from fabsim.sim.report import Report
from fabsim.sim.thermoforming.inputs import ThermoformInputs
from fabsim.sim.thermoforming.pipeline import thermoform

R = 30.0  # the sphere's radius: a 60 mm figure


def _colour(p: np.ndarray) -> np.ndarray:
    """A vertex colour that is a function of position (uint8 RGB)."""
    return np.stack([(p[:, 0] + R) * 4, (p[:, 1] + R) * 4, (p[:, 2] + R) * 4], axis=1).astype(np.uint8)


def _ragged_sphere(path: Path, top_mm: float = 1.1, seed: int = 0) -> tuple[Path, float, float]:
    """A sphere with its faces below a jagged, noisy height (0..top_mm above its lowest
    point) removed, with vertex colours; returns (file, the rim's highest point above the
    scan's lowest point, the scan's lowest point above the sphere's)."""
    s = trimesh.creation.icosphere(subdivisions=5, radius=R)
    v, f = np.asarray(s.vertices), np.asarray(s.faces)
    c = v[f].mean(axis=1)
    rng = np.random.default_rng(seed)
    ang = np.arctan2(c[:, 1], c[:, 0])
    jag = 0.5 * top_mm * (1 + np.sin(7 * ang)) * rng.uniform(0.6, 1.0, len(f))
    keep = c[:, 2] - v[:, 2].min() > jag
    m = trimesh.Trimesh(v, f[keep], vertex_colors=_colour(v), process=False)
    m.remove_unreferenced_vertices()
    m.export(path)
    rim = np.unique(m.edges[trimesh.grouping.group_rows(m.edges_sorted, require_count=1)])
    low = float(m.vertices[:, 2].min())
    return path, float(m.vertices[rim, 2].max() - low), low + R


def _closed(m: model_io.MoldMesh) -> trimesh.Trimesh:
    tm = trimesh.Trimesh(m.vertices, m.faces, process=False)
    assert tm.is_watertight and tm.is_winding_consistent and tm.volume > 0
    return tm


def _cap_volume(h: float) -> float:
    """Volume of the sphere's cap of height h (the part the cut removes)."""
    return np.pi * h * h * (3 * R - h) / 3


def test_ragged_base_is_cut_just_above_its_rim_and_capped(tmp_path):
    path, rim, low = _ragged_sphere(tmp_path / "bust.ply")
    assert 0.5 < rim < 1.5  # (faces were dropped by their centres: the rim passes 1.1 mm a little)
    m = model_io.load_mold(path)
    z_cut = rim + base_cut.BASE_CUT_MARGIN_MM
    tm = _closed(m)
    assert m.vertices[:, 2].max() == pytest.approx(2 * R - low - z_cut, abs=1e-3)
    assert tm.volume == pytest.approx(4 / 3 * np.pi * R**3 - _cap_volume(low + z_cut), rel=3e-3)
    # the cap is the flat disc on the bed, facing down
    cap = m.faces[m.capped_faces]
    assert m.open_base_loops == 1 and len(cap)
    assert np.allclose(m.vertices[cap][..., 2], 0.0)
    assert np.all(tm.face_normals[m.capped_faces][:, 2] < -0.999)
    assert any(f"open base cut flat {z_cut:.2f} mm" in w for w in m.warnings), m.warnings
    # the kept part's colours are the file's (the cut keeps the equator: same xy box)
    f = trimesh.load(path, process=False)
    fv = np.asarray(f.vertices)
    shift = np.r_[-0.5 * (fv[:, :2].min(axis=0) + fv[:, :2].max(axis=0)), -(fv[:, 2].min() + z_cut)]
    assert fv[:, 2].min() == pytest.approx(low - R)
    d, i = cKDTree(fv + shift).query(m.vertices)
    above = m.vertices[:, 2] > 1e-6  # not on the cut outline
    assert np.all(d[above] < 1e-6)
    np.testing.assert_array_equal(m.vertex_colors[above], np.asarray(f.visual.vertex_colors)[i[above], :3])
    # the cut outline's colours lie between their edge's ends' (interpolated, not made up)
    assert np.all(m.vertex_colors[~above].astype(int) <= np.asarray(f.visual.vertex_colors)[:, :3].max(axis=0))


def test_the_cut_keeps_uvs(tmp_path):
    """UVs linear in position stay that function of position through the cut (the cut
    outline's are interpolated along its edges); the cap's corners have none (0)."""
    s = trimesh.creation.icosphere(subdivisions=4, radius=R)
    v, f = np.asarray(s.vertices), np.asarray(s.faces)
    c = v[f].mean(axis=1)
    f = f[c[:, 2] + R > 0.55 * (1 + np.sin(7 * np.arctan2(c[:, 1], c[:, 0])))]
    uv = np.c_[v[:, 0] / 80 + 0.5, v[:, 2] / 80 + 0.5]
    lines = [f"v {a:.9f} {b:.9f} {z:.9f}" for a, b, z in v] + [f"vt {a:.9f} {b:.9f}" for a, b in uv]
    lines += [f"f {a + 1}/{a + 1} {b + 1}/{b + 1} {z + 1}/{z + 1}" for a, b, z in f]
    (tmp_path / "scan.obj").write_text("\n".join(lines) + "\n")
    Image.new("RGB", (8, 8), (200, 30, 30)).save(tmp_path / "tex.png")
    m = model_io.load_mold(tmp_path / "scan.obj", texture=tmp_path / "tex.png")
    assert m.base_cut_mm is not None and m.colour_source == "uv-texture"
    surf = ~m.capped_faces
    p = m.vertices[m.faces[surf]]   # placed: x centred, z from the cut; u, v of the file's x and z
    x0 = 0.5 * (v[:, 0].min() + v[:, 0].max())
    z0 = v[np.unique(f), 2].min() + m.base_cut_mm
    np.testing.assert_allclose(m.corner_uv[surf][..., 0], (p[..., 0] + x0) / 80 + 0.5, atol=1e-7)
    np.testing.assert_allclose(m.corner_uv[surf][..., 1], (p[..., 2] + z0) / 80 + 0.5, atol=1e-7)


def test_ragged_base_thermoforms(tmp_path):
    path, _, _ = _ragged_sphere(tmp_path / "bust.ply")
    res = thermoform(ThermoformInputs(mold_path=str(path), max_area_mm2=16.0, pressure_steps=6, hold_steps=1,
                                      dpi=50, preview=False, threads=1))
    rep = res.report.data
    assert any("open base cut flat" in w for w in rep["warnings"]), rep["warnings"]
    assert rep["mesh"]["mold_capped_base_loops"] == 1


def test_base_cut_setting_height_off_and_limits(tmp_path):
    path, rim, low = _ragged_sphere(tmp_path / "bust.ply")
    m = model_io.load_mold(path, base_cut_setting="2.5")
    assert m.vertices[:, 2].max() == pytest.approx(2 * R - low - 2.5, abs=1e-4)
    with pytest.raises(InputError, match=f"rim reaches {rim:.2f} mm.*--base-cut off"):
        model_io.load_mold(path, base_cut_setting="off")
    with pytest.raises(InputError, match="leaves the base open"):
        model_io.load_mold(path, base_cut_setting="0.3")
    with pytest.raises(InputError, match="not below the model's top"):
        model_io.load_mold(path, base_cut_setting="70")
    # a rim reaching past the lowest 5 % (3 mm of 60) is not cut unasked
    deep, deep_rim, _ = _ragged_sphere(tmp_path / "deep.ply", top_mm=3.4)
    assert deep_rim > 3.0 - base_cut.BASE_CUT_MARGIN_MM
    z = deep_rim + base_cut.BASE_CUT_MARGIN_MM
    with pytest.raises(InputError, match=f"rim reaches {deep_rim:.2f} mm.*lowest 5 %.*--base-cut {z:.2f} cuts") as ei:
        model_io.load_mold(deep)
    assert "deep.ply" in str(ei.value)
    cut = model_io.load_mold(deep, base_cut_setting=f"{z:.2f}")
    assert cut.base_cut_mm == pytest.approx(z, abs=0.006) and _closed(cut)
    # the auto cut's own limit: a rim inside the band whose margin would pass it
    with pytest.raises(InputError, match="rim reaches 2.95 mm.*at 3.05 mm would remove more than the lowest 5 %"):
        base_cut.cut_height("x.ply", "auto", 2.95, 60.0)
    assert base_cut.parse_base_cut(" AUTO ") == "auto" and base_cut.parse_base_cut("1.50") == "1.5"
    for bad in ("-1", "0", "nan", "inf", "flat"):
        with pytest.raises(InputError, match="--base-cut"):
            base_cut.parse_base_cut(bad)


def test_flat_open_base_is_capped_without_a_cut(tmp_path):
    c = trimesh.creation.cylinder(radius=20.0, height=30.0, sections=64)
    p = tmp_path / "cup.stl"
    trimesh.Trimesh(c.vertices, c.faces[c.face_normals[:, 2] > -0.99], process=False).export(p)
    m = model_io.load_mold(p)
    assert m.vertices[:, 2].max() == pytest.approx(30.0) and not m.warnings


def test_clip_carries_linear_fields_exactly():
    """A field linear in position, cut by the plane, stays that field; areas above add up."""
    rng = np.random.default_rng(1)
    corners = rng.uniform(-1, 1, (200, 3, 3))
    field = corners @ np.array([[1.0, 2.0], [-3.0, 0.5], [0.25, 4.0]])
    kept, f2 = base_cut.clip_above(corners, field, 0.1, snap_mm=0.0)
    np.testing.assert_allclose(f2, kept @ np.array([[1.0, 2.0], [-3.0, 0.5], [0.25, 4.0]]), atol=1e-12)
    assert np.all(kept[:, :, 2] >= 0.1 - 1e-15)
    # the winding is the face's: every kept triangle's normal points as its face's does
    n0 = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    n1 = np.cross(kept[:, 1] - kept[:, 0], kept[:, 2] - kept[:, 0])
    big = np.linalg.norm(n1, axis=1) > 1e-9
    # each kept triangle comes from a face whose normal it shares in direction
    unit0 = n0 / np.linalg.norm(n0, axis=1)[:, None]
    unit1 = n1[big] / np.linalg.norm(n1[big], axis=1)[:, None]
    assert np.all(np.max(unit1 @ unit0.T, axis=1) > 1 - 1e-9)


def _holed_sphere(path: Path, radius_mm: float) -> Path:
    """A closed sphere with the faces within radius_mm of a point on its equator removed."""
    s = trimesh.creation.icosphere(subdivisions=4, radius=R)
    c = s.triangles_center
    keep = np.linalg.norm(c - [R, 0.0, 0.0], axis=1) > radius_mm
    trimesh.Trimesh(s.vertices, s.faces[keep], process=False).export(path)
    return path


def test_small_side_hole_is_filled_with_a_warning(tmp_path):
    m = model_io.load_mold(_holed_sphere(tmp_path / "holed.stl", 3.0))
    tm = _closed(m)
    assert tm.volume == pytest.approx(4 / 3 * np.pi * R**3, rel=0.01)
    assert m.open_base_loops == 0 and not m.capped_faces.any()
    w = [w for w in m.warnings if w.startswith("filled a hole")]
    assert len(w) == 1, m.warnings
    assert re.search(r"centred at \(2\d\.\d, -?0\.\d, 30\.\d\) mm: \d+\.\d\d mm²", w[0]), w


def test_large_side_hole_is_refused_with_its_place(tmp_path):
    with pytest.raises(InputError, match=r"too large to fill.*centred at \(2\d\.\d, -?0\.\d, 30\.\d\) mm") as ei:
        model_io.load_mold(_holed_sphere(tmp_path / "torn.stl", 12.0))
    assert "torn.stl" in str(ei.value)


def test_hydrograph_says_the_open_base_is_not_dipped(tmp_path):
    path, _, _ = _ragged_sphere(tmp_path / "bust.ply")
    rep = Report("hydrograph", {})
    record_model_warnings(rep, model_io.load_mold(path, rotate_deg=(30.0, 0.0, 0.0), work_area_mm=1e9))
    assert any("open base" in w and "not dipped" in w for w in rep.data["warnings"]), rep.data["warnings"]


def test_hydrograph_dips_a_ragged_scan_and_leaves_its_base_out(tmp_path):
    """The whole pipeline on the ragged sphere, coarse Stokes: it runs, says the base is not
    dipped for, and the coverage (of the surface without the cap) is a fraction."""
    path, _, _ = _ragged_sphere(tmp_path / "bust.ply")
    res = hydrograph(HydrographInputs(model_path=str(path), scale=0.5, film_model="stokes", dpi=10,
                                      depth_step_mm=2.0, contour_edge_mm=2.0, preview=False))
    rep = res.report.data
    assert any("not dipped" in w for w in rep["warnings"]), rep["warnings"]
    # the film lands on the cap too (it faces the water), but the cap is no surface to cover
    hit = np.unique(res.landed_face[res.landed_face >= 0])
    capped = res.mold.capped_faces
    assert capped[hit].any()
    area = model_io.face_areas(res.mold.vertices, res.mold.faces)
    hit = hit[~capped[hit]]
    assert rep["coverage"]["fraction"] == pytest.approx(area[hit].sum() / area[~capped].sum(), rel=1e-12)


def _cli(argv: list[str], capfd) -> tuple[int, str, str]:
    from fabsim.app.cli.main import main

    try:
        rc = main(argv)
    except SystemExit as exc:
        rc = exc.code if isinstance(exc.code, int) else 2
    out, err = capfd.readouterr()
    return rc, out, err


@pytest.mark.parametrize("command", ["thermoform", "hydrograph", "fit-material", "droplets", "device calibrate"])
def test_every_mold_command_offers_base_cut(command, capfd):
    rc, out, _ = _cli([*command.split(), "--help"], capfd)
    assert rc == 0 and "--base-cut auto|off|MM" in out and "lowest 5 %" in " ".join(out.split())


@pytest.mark.parametrize("value, problem", [("off", "--base-cut off"), ("flat", "--base-cut must be")])
def test_cli_refuses_in_one_line(tmp_path, capfd, value, problem):
    path, _, _ = _ragged_sphere(tmp_path / "bust.ply")
    rc, _, err = _cli(["thermoform", str(path), "--base-cut", value, "--out", str(tmp_path / "out")], capfd)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1 and problem in lines[0], err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("argv,field", [
    (["thermoform", "m.obj"], "base_cut"), (["hydrograph", "m.obj"], "base_cut"),
    (["fit-material", "x.csv"], "base_cut"), (["droplets", "drop-on-model", "--model", "m.obj"], "model_base_cut"),
    (["device", "calibrate", "scan.ply", "--model", "m.obj"], "base_cut")])
def test_base_cut_parses_on_every_command(argv, field):
    from fabsim.app.cli.main import build_parser

    def parse(extra):
        return getattr(build_parser().parse_args(argv + extra), field)

    assert parse([]) == "auto"
    assert base_cut.parse_base_cut(parse(["--base-cut", "2"])) == "2"
    assert parse(["--base-cut", "off"]) == "off"


def test_many_pinholes_are_one_warning(tmp_path):
    """A noisy scan's pinholes (here 8, one face each, far apart): filled, said once with the largest."""
    s = trimesh.creation.icosphere(subdivisions=4, radius=R)
    c = s.triangles_center
    spots = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [1, 1, 1], [-1, -1, 1], [1, -1, 1.0]])
    spots = R * spots / np.linalg.norm(spots, axis=1)[:, None]
    drop = np.unique([np.argmin(np.linalg.norm(c - p, axis=1)) for p in spots])
    keep = np.ones(len(c), bool)
    keep[drop] = False
    trimesh.Trimesh(s.vertices, s.faces[keep], process=False).export(tmp_path / "pinholes.stl")
    m = model_io.load_mold(tmp_path / "pinholes.stl")
    _closed(m)
    assert len(m.warnings) == 1 and m.warnings[0].startswith(f"filled {len(drop)} holes, "), m.warnings
    assert m.base_cut_mm is None


def test_a_hole_down_the_side_to_the_bed_is_refused_as_a_hole(tmp_path):
    """A cube missing a side face: its hole comes down to the bed, but no cut could close it."""
    b = trimesh.creation.box(extents=[20, 20, 20])
    side = np.flatnonzero(b.face_normals[:, 0] > 0.99)
    keep = np.ones(len(b.faces), bool)
    keep[side] = False
    trimesh.Trimesh(b.vertices, b.faces[keep], process=False).export(tmp_path / "open_side.stl")
    with pytest.raises(InputError, match="rim reaches 20.00 mm.*it is a hole, not a base: close the mesh"):
        model_io.load_mold(tmp_path / "open_side.stl")
