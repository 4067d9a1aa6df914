"""Multi-immersion hydrographics (thesis §3.5): least-stretch segmentation,
eq 3.7 seam weights with geodesic distances (against the analytic distance on
a plane and a sphere), the pipeline's outputs on a box one dip cannot cover,
and bad input (one clear line, exit 2)."""
from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from fabsim.app.cli.main import main as cli_main
from fabsim.sim.hydrographics import viscous_sheet
from fabsim.sim.hydrographics.dip_stretch import DipStretch, dip_stretch, load_reference
from fabsim.sim.errors import InputError
from fabsim.sim.hydrographics.inputs import HydrographInputs
from fabsim.sim.hydrographics.pipeline import hydrograph
from fabsim.sim.hydrographics.placement import read_pose_file
from fabsim.sim.hydrographics.inputs import MultiImmersionInputs, parse_directions
from fabsim.sim.hydrographics.multi_immersion import multi_immersion, run_multi_immersion, segment, write_multi_immersion_outputs
from fabsim.sim.pattern_image import rgb_to_cmyk
from fabsim.sim.hydrographics.seam_weights import GeodesicDistance, boundary_segments, seam_weights

H = 5.0
# the box's probe set: straight down, the four edges first, two corners first
PROBES = [(0, 0, -1), (1, 0, -1), (-1, 0, -1), (0, 1, -1), (0, -1, -1), (1, 1, -1), (-1, -1, -1)]
CHOSEN = [(1, 1, -1), (-1, -1, -1)]
FULL = {"dpi": 50, "depth_step_mm": 1.0, "contour_edge_mm": 1.0, "track_spacing_mm": 1.0}


# --------------------------------------------------------------------------- geodesic seam weights


def _plane(nx=87, ny=30, jitter=0.15, seed=0):
    x, y = np.meshgrid(np.linspace(-30, 30, nx), np.linspace(-10, 10, ny))
    v = np.c_[x.ravel(), y.ravel(), np.zeros(x.size)]
    v[:, :2] += np.random.default_rng(seed).uniform(-jitter, jitter, (len(v), 2))
    idx = np.arange(nx * ny).reshape(ny, nx)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    return v, np.r_[np.c_[a, b, d], np.c_[a, d, c]]


def _segment_points(v, f, inside, samples=12):
    """Dense points on the region boundary curve (the midpoint segments)."""
    pts = []
    for curve in boundary_segments(f, inside):
        (fa, ba), (fb, bb) = curve
        pa, pb = np.asarray(ba) @ v[f[fa]], np.asarray(bb) @ v[f[fb]]
        t = np.linspace(0, 1, samples)[:, None]
        pts.append(pa + t * (pb - pa))
    return np.concatenate(pts)


def test_plane_geodesic_distance_and_band_width_are_exact():
    """On a plane the geodesic distance to the boundary is the Euclidean distance to
    the boundary polyline: the weight of region 0 is 1 - d/H out to d = H, then 0."""
    v, f = _plane()
    inside = v[:, 0] < 3.0 * np.sin(v[:, 1] / 4.0)          # a wavy boundary
    d = GeodesicDistance(v, f).to_region_boundary(inside)
    bp = _segment_points(v, f, inside)
    exact = np.sqrt(((v[:, None, :2] - bp[None, :, :2]) ** 2).sum(axis=2)).min(axis=1)
    near = exact < 3 * H
    assert np.abs(d[near] - exact[near]).max() < 0.05 * H
    region = np.where(inside, 0, 1)
    w, raw, dist = seam_weights(v, f, region, np.ones((2, len(v)), bool), H)
    out = ~inside
    assert np.all(raw[0][inside] == 1.0)
    band = out & (raw[0] > 0)
    assert np.abs(raw[0][out] - np.clip(1 - d[out] / H, 0, 1)).max() < 1e-12
    # the band ends at H geodesically (within the distance error)
    assert exact[band].max() == pytest.approx(H, abs=0.3)
    assert np.all(raw[0][out & (exact > H + 0.25)] == 0.0)
    assert np.abs(w.sum(axis=0) - 1).max() < 1e-12


def test_sphere_band_is_h_wide_in_great_circle_distance():
    """A polar cap on an Ø40 mm sphere: the weight falls to 0 at H of arc from the cap's boundary."""
    R = 20.0
    s = trimesh.creation.icosphere(subdivisions=5, radius=R)
    v, f = np.asarray(s.vertices), np.asarray(s.faces)
    inside = v[:, 2] > 0.5 * R
    d = GeodesicDistance(v, f).to_region_boundary(inside)
    bp = _segment_points(v, f, inside)
    bp = R * bp / np.linalg.norm(bp, axis=1, keepdims=True)
    cosang = np.clip((v @ bp.T) / (R * R), -1, 1)
    exact = R * np.arccos(cosang.max(axis=1))
    near = ~inside & (exact < 3 * H)
    assert np.abs(d[near] - exact[near]).max() < 0.03 * H + 0.02 * exact[near].max()
    region = np.where(inside, 0, 1)
    _, raw, _ = seam_weights(v, f, region, np.ones((2, len(v)), bool), H)
    band = ~inside & (raw[0] > 0)
    assert exact[band].max() == pytest.approx(H, abs=0.25)
    assert np.all(raw[0][~inside & (exact > H + 0.25)] == 0.0)


def test_weights_ignore_directions_that_do_not_reach_a_vertex():
    v, f = _plane()
    region = np.where(v[:, 0] < 0, 0, 1)
    cov = np.ones((2, len(v)), bool)
    cov[0, v[:, 0] > 2.0] = False          # dip 0's film stops 2 mm past the boundary
    region[(v[:, 0] > 25)] = -1            # nobody reaches the far end
    cov[1, v[:, 0] > 25] = False
    w, raw, _ = seam_weights(v, f, region, cov, H)
    assert np.all(raw[0][v[:, 0] > 2.0] == 0.0)
    got = region >= 0
    assert np.abs(w[:, got].sum(axis=0) - 1).max() < 1e-12
    assert np.all(w[:, ~got] == 0.0)


# --------------------------------------------------------------------------- segmentation


def _fake_dip(direction, vs, fs):
    return DipStretch(direction=np.asarray(direction, float), pose={}, face_stretch=fs, vertex_stretch=vs,
                      face_covered=np.isfinite(fs), runtime_s=0.0, report={})


def test_segmentation_without_seam_cost_picks_the_least_stretch_direction():
    # λ = 0 and no minimum area: the labelling is §3.5.1's per-triangle rule; each vertex
    # takes one of its triangles' directions that reaches it
    v, f = _plane(nx=12, ny=6)
    rng = np.random.default_rng(3)
    S = rng.uniform(1.0, 3.0, (3, len(v)))
    S[1, :5] = np.nan                       # dip 1 never reaches the first vertices
    S[:, 7] = np.nan                        # nobody reaches vertex 7
    FS = rng.uniform(1.0, 3.0, (3, len(f)))
    seg = segment([_fake_dip((0, 0, -1), S[i], FS[i]) for i in range(3)], v, f, seam_cost_mm=0.0,
                  min_region_area_mm2=0.0)
    assert np.array_equal(seg.face_region, np.argmin(FS, axis=0))
    ok = np.isfinite(S).any(axis=0)
    assert seg.region[7] == -1 and np.all(seg.region[ok] >= 0)
    assert np.all(seg.region[:5] != 1)
    for j in np.flatnonzero(ok):
        assert seg.region[j] in seg.face_region[np.any(f == j, axis=1)] or \
            seg.region[j] == np.nanargmin(np.where(np.isfinite(S[:, j]), S[:, j], np.inf))
    assert seg.labelling["least_stretch_per_triangle"]["regions"] == seg.labelling["regions"]
    summ = seg.summary()
    assert summ["uncovered"]["vertices"] == 1
    s_seg = S[seg.region[ok], np.flatnonzero(ok)]
    assert summ["worst_stretch"]["max"] == pytest.approx(s_seg.max())


# --------------------------------------------------------------------------- the box one dip cannot cover


@pytest.fixture(scope="module")
def box_path(tmp_path_factory):
    p = tmp_path_factory.mktemp("multi") / "box.stl"
    m = trimesh.creation.box((40.0, 40.0, 30.0))
    v, f = trimesh.remesh.subdivide_to_size(m.vertices, m.faces, max_edge=3.0)
    trimesh.Trimesh(v, f).export(p)
    return p


@pytest.fixture(scope="module")
def box_probes(box_path):
    return {d: dip_stretch(str(box_path), d) for d in PROBES}


def test_straight_dip_leaves_the_box_top_bare(box_path, box_probes):
    ref = load_reference(str(box_path))
    top = np.all(np.abs(ref.vertices[ref.faces][:, :, 2] - ref.vertices[:, 2].max()) < 1e-9, axis=1)
    cen = ref.vertices[ref.faces].mean(axis=1)
    inner_top = top & np.all(np.abs(cen[:, :2]) < 15.0, axis=1)
    straight = box_probes[(0, 0, -1)]
    # the film wraps over the top's rim; the flat top it closes over is not simulated
    assert straight.face_covered[inner_top].mean() < 0.02
    assert straight.face_covered[~top].mean() > 0.95
    tilted = box_probes[(1, 1, -1)]
    assert tilted.face_covered[inner_top].mean() > 0.95


def test_two_diagonal_dips_cover_the_box_with_less_stretch_than_any_single_dip(box_path, box_probes):
    ref = load_reference(str(box_path))
    every = segment(list(box_probes.values()), ref.vertices, ref.faces, ref.capped_faces)
    reachable = every.region >= 0
    A = every.vertex_area
    chosen = segment([box_probes[d] for d in CHOSEN], ref.vertices, ref.faces, ref.capped_faces)
    cover = A[(chosen.region >= 0) & reachable].sum() / A[reachable].sum()
    assert cover > 0.95
    worst = chosen.summary()["worst_stretch"]["max"]
    best_single = min(np.nanmax(d.vertex_stretch) for d in box_probes.values())
    assert worst < best_single
    # and against the one dip covering the reachable surface as well (> 95 %)
    full_singles = [np.nanmax(d.vertex_stretch) for d in box_probes.values()
                    if A[np.isfinite(d.vertex_stretch) & reachable].sum() > 0.95 * A[reachable].sum()]
    assert worst < 0.8 * min(full_singles)


@pytest.fixture(scope="module")
def box_run(box_path, tmp_path_factory):
    inp = MultiImmersionInputs(model_path=str(box_path), directions=CHOSEN, film_model="stokes", full_settings=FULL)
    res = multi_immersion(inp)
    out = tmp_path_factory.mktemp("multi_out") / "box"
    report = write_multi_immersion_outputs(res, out)
    return res, report, out


def test_box_run_outputs_and_report(box_run):
    res, rep, out = box_run
    for k in (1, 2):
        for name in (f"pattern_{k}.png", f"pattern_{k}_cmyk.tif", f"pose_{k}.json"):
            assert (out / name).is_file(), name
        pose = read_pose_file(str(out / f"pose_{k}.json"))
        r = pose["matrix"][:3, :3]
        d = np.asarray(CHOSEN[k - 1], float)
        assert np.allclose(r @ (d / np.linalg.norm(d)), [0, 0, -1], atol=1e-9)
    for name in ("segmentation.ply", "report.json"):
        assert (out / name).is_file()
    data = json.loads((out / "report.json").read_text())
    assert data["pipeline"] == "hydrograph-multi"
    # the diagonal dips stretch the Stokes film far beyond its validity: each printed dip says so,
    # and so the whole run is not ok
    assert data["ok"] is False and len(data["not_ok"]) == 2
    assert all(m.startswith(f"dip {k}: --film-model stokes") for k, m in zip((1, 2), data["not_ok"]))
    seg = data["segmentation"]
    assert seg["worst_stretch_vs_best_single_dip"]["segmentation_max"] is not None
    assert seg["uncovered"]["area_fraction"] < 0.05
    assert len(data["directions"]) == 2 and all(d["full"] is not None for d in data["directions"])
    assert data["blend"]["weight_sum_max_deviation"] < 1e-9
    assert "seam_weights" in data["operators"]["used"]
    assert "viscous_sheet" in data["operators"]["left_out"]


def test_box_weights_sum_to_one_at_every_covered_vertex(box_run):
    res = box_run[0]
    got = res.segmentation.region >= 0
    assert got.mean() > 0.95
    assert np.abs(res.weights[:, got].sum(axis=0) - 1.0).max() < 1e-12
    assert np.all(res.weights[:, ~got] == 0)
    # inside its own region a dip's weight is 1 before normalising: at least 1/k after
    own = res.weights[res.segmentation.region[got], np.flatnonzero(got)]
    assert own.min() >= 0.5 - 1e-12
    # a seam band exists and stays within H of the boundary
    band = got & (res.weights.max(axis=0) < 1 - 1e-9)
    assert band.any()
    other = 1 - res.segmentation.region[band]
    assert np.all(res.distance[other, np.flatnonzero(band)] <= H + 1e-9)


@pytest.fixture(scope="module")
def coloured_box(tmp_path_factory):
    m = trimesh.creation.box((40.0, 40.0, 30.0))
    v, f = trimesh.remesh.subdivide_to_size(m.vertices, m.faces, max_edge=3.0)
    colour = np.array([40, 160, 220, 255], dtype=np.uint8)    # one flat colour
    p = tmp_path_factory.mktemp("multi_col") / "box.ply"
    trimesh.Trimesh(v, f, vertex_colors=np.tile(colour, (len(v), 1)), process=False).export(p)
    return p, np.round(rgb_to_cmyk(colour[:3] / 255.0) * 255)


def test_one_direction_prints_the_single_dips_pattern(coloured_box):
    """With one direction every reached vertex has w = 1: the print is the single
    immersion's pattern (in CMYK) of the same pose and settings, except at the rim
    of the film the fast dip did not see land (w falls to 0 there)."""
    path, _ = coloured_box
    res = multi_immersion(MultiImmersionInputs(model_path=str(path), directions=[(1, 0, -1)], film_model="stokes",
                                               full_settings=FULL, preview=False))
    single = hydrograph(HydrographInputs(model_path=str(path), pose=tuple(res.dips[0].pose["pose"]),
                                         film_model="stokes", preview=False, **FULL))
    expect = np.clip(np.round(rgb_to_cmyk(single.pattern_rgb / 255.0) * 255), 0, 255).astype(int)
    got = res.prints[0].cmyk.astype(int)
    inked = expect.sum(axis=2) > 0
    assert inked.sum() > 1000
    same = np.abs(got - expect).max(axis=2) <= 1
    assert same[inked].mean() > 0.97
    assert np.all(got <= expect + 1)


def test_coloured_print_is_weight_times_colour(coloured_box):
    """Two dips of a flat-coloured box: each print is w·c, every channel of c scaled
    by one w in [0, 1]; w = 1 in the dip's region, below it in the seam band."""
    path, c = coloured_box
    res = multi_immersion(MultiImmersionInputs(model_path=str(path), directions=CHOSEN, film_model="stokes",
                                               full_settings=FULL, preview=False))
    for pr in res.prints:
        ink = pr.cmyk.astype(float)
        inked = ink.sum(axis=2) > 0
        assert inked.sum() > 1000
        w = ink[inked][:, 0] / c[0]
        assert np.abs(ink[inked] - np.outer(w, c)).max() <= 2.0
        assert w.max() <= 1 + 1 / c[0] and w.max() > 0.99 and (w < 0.9).any()


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("arg, words", [
    ("0,0,-1;0,0,1", "direction 2: dipping direction (0, 0, 1) points up"),
    ("0,0,-1;0,0,0", "zero vector"),
    ("0,0,-1;1,0", "must be 3 finite numbers"),
    ("0,0,-1;a,b,c", "is not 3 comma-separated numbers"),
    ("0,0,-1;0,0,-1", "repeats direction 1"),
])
def test_bad_directions_give_one_clear_error(box_path, tmp_path, capsys, arg, words):
    out = tmp_path / "out"
    rc = cli_main(["hydrograph", str(box_path), "--directions", arg, "--out", str(out), "--film-model", "stokes"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and words in err[0], err
    assert not out.exists()


def test_unreadable_or_malformed_json_directions(box_path, tmp_path, capsys):
    cases = [("bad.json", "[[0,0,-1], [1,0", "not a readable JSON directions file"),
             ("empty.json", "[]", "non-empty list"),
             ("short.json", "[[0,0,-1],[1,0]]", "direction 2 must be 3 numbers"),
             ("up.json", "{\"directions\": [[0,0,-1],[0,1,0.5]]}", "points up")]
    for name, text, words in cases:
        p = tmp_path / name
        p.write_text(text)
        rc = cli_main(["hydrograph", str(box_path), "--directions", str(p), "--out", str(tmp_path / "o")])
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and len(err) == 1 and words in err[0] and str(p) in err[0], err
    rc = cli_main(["hydrograph", str(box_path), "--directions", str(tmp_path / "missing.json")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "directions file not found" in err[0]


def test_directions_with_a_pose_is_an_error(box_path, capsys):
    rc = cli_main(["hydrograph", str(box_path), "--directions", "0,0,-1", "--pose", "10,0,0,0,0,0"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "drop --pose" in err[0]


def test_parse_directions_forms(tmp_path):
    assert parse_directions("0,0,-1; 1,0,-1;")[0] == [[0, 0, -1], [1, 0, -1]]
    p = tmp_path / "d.json"
    p.write_text(json.dumps({"directions": [[0, 0, -1], [0.5, 0, -1]]}))
    assert parse_directions(str(p)) == ([[0, 0, -1], [0.5, 0, -1]], str(p))
    with pytest.raises(InputError):
        parse_directions("")


def test_single_dip_cli_unchanged(box_path, tmp_path):
    out = tmp_path / "single"
    rc = cli_main(["hydrograph", str(box_path), "--dpi", "25", "--no-preview", "--quiet", "--out", str(out)])
    assert rc == 0
    rep = json.loads((out / "report.json").read_text())
    # the single dip's own default film model (auto), not the multi-immersion's (viscous)
    assert rep["pipeline"] == "hydrograph" and rep["film_model"]["requested"] == "auto"
    assert (out / "pattern.png").is_file()


def test_cow_three_dips_cover_it_with_less_stretch_than_any_one(tmp_path):
    """The bundled cow (scale 60, ~100 mm): three dips reach > 99 % of the surface, more
    than any one of them, and the σ1 they print with (p95) is well below the best single dip's."""
    from fabsim.resources import model_path

    path = str(model_path("spot", "spot_triangulated.obj"))
    dirs = [(1, 0, -1), (-1, 0, -1), (0, 1, -1)]
    ref = load_reference(path, scale=60.0)
    dips = [dip_stretch(path, d, scale=60.0) for d in dirs]
    seg = segment(dips, ref.vertices, ref.faces, ref.capped_faces)
    s = seg.summary()
    assert s["reached_area_fraction"] > 0.99
    assert s["reached_area_fraction"] > max(d["reached_area_fraction"] for d in s["single_dips"])
    assert s["worst_stretch"]["p95"] < 0.7 * min(d["stretch"]["p95"] for d in s["single_dips"])
    w, _, _ = seam_weights(ref.vertices, ref.faces, seg.region, seg.reached, H)
    got = seg.region >= 0
    assert np.abs(w[:, got].sum(axis=0) - 1).max() < 1e-12


def test_cancel_stops_and_writes_nothing(box_path, tmp_path):
    from fabsim.sim.errors import Cancelled

    seen = []
    out = tmp_path / "cancelled"
    inp = MultiImmersionInputs(model_path=str(box_path), directions=CHOSEN, film_model="stokes", full_settings=FULL)
    with pytest.raises(Cancelled):
        run_multi_immersion(inp, out, progress=lambda f, m: seen.append((f, m)), cancel=lambda: len(seen) > 3)
    assert not out.exists()
    assert seen and all(0.0 <= f <= 1.0 for f, _ in seen) and seen[0][1].startswith("dip 1/2")


def test_geodesic_distance_converges_with_steiner_points():
    """Refining the Steiner-point graph brings the distance to the cap boundary of a
    sphere towards the great-circle distance (plain edge Dijkstra, k = 0, is far off)."""
    R = 20.0
    s = trimesh.creation.icosphere(subdivisions=4, radius=R)
    v, f = np.asarray(s.vertices), np.asarray(s.faces)
    inside = v[:, 2] > 0.5 * R
    bp = _segment_points(v, f, inside)
    bp = R * bp / np.linalg.norm(bp, axis=1, keepdims=True)
    exact = R * np.arccos(np.clip((v @ bp.T) / (R * R), -1, 1).max(axis=1))
    near = ~inside & (exact < 2 * H)
    errs = []
    for k in (0, 1, 2, 4):
        d = GeodesicDistance(v, f, steiner_points=k).to_region_boundary(inside)
        errs.append(np.abs(d[near] - exact[near]).max())
    assert all(a > b for a, b in zip(errs, errs[1:])), errs
    assert errs[0] > 1.0 and errs[-1] < 0.1


def test_bad_seam_width(box_path, capsys):
    rc = cli_main(["hydrograph", str(box_path), "--directions", "0,0,-1", "--seam-width", "-1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "--seam-width" in err[0]


def test_a_printed_dip_that_is_not_ok_makes_the_run_not_ok(box_path, monkeypatch):
    """Converged or honest across dips: a full dip whose viscous Newton stops short (cut to one
    iteration here) is not ok on its own, and the multi-immersion run says so, naming the dip."""
    monkeypatch.setattr(viscous_sheet, "VISCOUS_NEWTON_MAX_ITER", 1)
    res = multi_immersion(MultiImmersionInputs(model_path=str(box_path), directions=CHOSEN[:1], film_model="viscous",
                                               full_settings=FULL))
    data = res.report.finish(ok=True)
    assert data["ok"] is False
    assert any(m.startswith("dip 1: ") and "Newton solve stopped short" in m for m in data["not_ok"])
    full = data["directions"][0]["full"]
    assert full["ok"] is False and full["not_ok"]
