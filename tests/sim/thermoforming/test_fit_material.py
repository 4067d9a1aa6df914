"""`fabsim fit-material` (issue 3 item 4, thesis §4.6): σ0 and K by grid search.

- Recovery: a measurement generated here by the simulation itself with known
  (σ0, K) — a free-inflation curve, and grid nodes formed over the thesis'
  truncated cone — is fitted back; the best point lies within one coarse grid
  step of the truth (off-grid truth for the inflation curve).
- The Dask path runs against a real `distributed.LocalCluster` and gives the
  same errors as the local process pool.
- Resume: a repeated fit does no new runs (counted in the report and checked on
  the cache files); an interrupted fit (cancel, and Ctrl-C on the real command
  line) leaves no output folder and resumes from the runs it finished.
- Bad CSV input: exit 2, one line on stderr naming the file and the line, nothing written.

Coarse sheets (20 mm²) and short schedules keep every run well under a second.
"""
from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tests import molds
from fabsim.app.cli import main as cli
from fabsim.sim.errors import Cancelled, InputError
from fabsim.sim.outputs import RESULT_MANIFEST
from fabsim.sim.thermoforming.fit_material import FitInputs, fit_material, locate_points, read_measurement, run_fit_material
from fabsim.sim.thermoforming.pipeline import thermoform
from fabsim.sim.thermoforming.inputs import ThermoformInputs

# free inflation: a clamped 110 mm circle up to 100 Pa in 10 steps
INFL = dict(max_area_mm2=20.0, pressure_steps=10)
INFL_P = 100.0
# forming over the truncated cone, short schedule
CONE = dict(max_area_mm2=20.0, pressure_steps=10, hold_steps=10)


def _inflation_csv(path: Path, sigma0: float, hardening: float, youngs: float = 1.0) -> Path:
    """The bubble test run straight through the thermoforming pipeline (not through the fit code)."""
    r = thermoform(ThermoformInputs(no_mold=True, sheet_shape="circle", yield_stress_pa=sigma0,
                                    hardening_pa=hardening, youngs_modulus_mpa=youngs, pressure_pa=INFL_P,
                                    preview=False, threads=1, **INFL))
    fi = r.report.data["free_inflation"]
    rows = list(zip(fi["pressure_pa"], fi["apex_height_mm"]))[1::2]   # every other step, as a measurement would
    path.write_text("pressure_pa,apex_height_mm\n" + "".join(f"{p!r},{a!r}\n" for p, a in rows))
    return path


def _inflation_inputs(csv: Path, tmp: Path, **kw) -> FitInputs:
    base = dict(measurement_path=str(csv), pressure_pa=INFL_P, workers=2, cache_dir=str(tmp / "cache"), **INFL)
    base.update(kw)
    return FitInputs(**base)


def _log_steps(a: float, b: float, ratio: float) -> float:
    return abs(math.log(a / b)) / math.log(ratio)


def test_free_inflation_fit_recovers_known_parameters(tmp_path):
    truth = (300.0, 1500.0)  # deliberately between the grid points
    csv = _inflation_csv(tmp_path / "bubble.csv", *truth)
    inp = _inflation_inputs(csv, tmp_path, sigma0_range_pa=(55.0, 880.0), hardening_range_pa=(250.0, 4000.0),
                            sigma0_steps=5, hardening_steps=5, refine_steps=5)
    rep = run_fit_material(inp, tmp_path / "out")
    fit = json.loads((tmp_path / "out" / "fit.json").read_text())
    best = fit["best"]
    ratio = fit["grid_step"]["sigma0_ratio"]
    assert ratio == pytest.approx(2.0)
    assert _log_steps(best["sigma0_pa"], truth[0], ratio) <= 1.0 + 1e-9, best
    assert _log_steps(best["hardening_pa"], truth[1], fit["grid_step"]["hardening_ratio"]) <= 1.0 + 1e-9, best
    # the coarse grid, the finer grid around its best, and the best is the smallest error of all runs
    assert [s["name"] for s in fit["stages"]] == ["coarse", "fine"]
    errs = [r["error_mm"] for r in fit["runs"] if r["error_mm"] is not None]
    assert best["rms_error_mm"] == min(errs)
    coarse = np.asarray(fit["stages"][0]["error_mm"], dtype=float)
    assert coarse.shape == (1, 5, 5)
    assert best["rms_error_mm"] <= np.nanmin(coarse)
    # every worker ran single-threaded
    assert {r["threads"] for r in fit["runs"] if not r["cached"]} == {1}
    # outputs and report
    out = tmp_path / "out"
    assert sorted(p.name for p in out.iterdir()) == [RESULT_MANIFEST, "error_surface.png", "fit.json", "report.json"]
    from PIL import Image

    with Image.open(out / "error_surface.png") as im:
        assert im.size[0] > 300 and im.size[1] > 300
    assert rep["pipeline"] == "fit_material" and rep["ok"] is True
    for key in ("inputs", "timings_s", "operators", "error", "warnings", "runs", "best"):
        assert key in rep
    assert {"coarse_grid", "fine_grid", "total"} <= set(rep["timings_s"])
    assert rep["runs"]["total"] == len(fit["runs"]) == rep["runs"]["new"] + rep["runs"]["from_cache"]
    assert rep["runs"]["executor"] == "process_pool" and rep["runs"]["workers"] == 2


def test_fit_youngs_recovers_y(tmp_path):
    csv = _inflation_csv(tmp_path / "bubble.csv", 220.0, 1000.0, youngs=2.0)
    inp = _inflation_inputs(csv, tmp_path, sigma0_range_pa=(110.0, 440.0), hardening_range_pa=(500.0, 2000.0),
                            sigma0_steps=3, hardening_steps=3, fit_youngs=True, youngs_range_mpa=(0.5, 2.0),
                            youngs_steps=3, refine_steps=0)
    res = fit_material(inp)
    assert res.best["youngs_mpa"] == pytest.approx(2.0)
    assert res.best["sigma0_pa"] == pytest.approx(220.0)
    assert np.asarray(res.stages[0]["error_mm"], dtype=float).shape == (3, 3, 3)


def test_grid_nodes_over_the_cone_recover_known_parameters(tmp_path):
    """Printed grid nodes formed over the thesis' truncated cone (§4.6)."""
    mold = molds.write_stl(molds.truncated_cone_solid(segments=48), tmp_path / "cone.stl")
    truth = (220.0, 1000.0)
    r = thermoform(ThermoformInputs(mold_path=str(mold), yield_stress_pa=truth[0], hardening_pa=truth[1],
                                    preview=False, threads=1, **CONE))
    # nodes of a 10 mm grid; the measured 3D point is the formed sheet at the node,
    # from the flat triangle's barycentric coordinates (computed here without the fit code)
    g = np.arange(-40.0, 40.1, 10.0)
    uv = np.array([(u, v) for u in g for v in g]) + 0.37   # off the mesh vertices
    xy, f = r.sheet.rest_xy, r.sheet.faces
    rows = []
    for p in uv:
        for tri in f:
            a, b, c = xy[tri]
            m = np.array([b - a, c - a]).T
            l1, l2 = np.linalg.solve(m, p - a)
            if min(l1, l2, 1 - l1 - l2) >= -1e-12:
                x = (1 - l1 - l2) * r.x_formed[tri[0]] + l1 * r.x_formed[tri[1]] + l2 * r.x_formed[tri[2]]
                rows.append((*p, *x))
                break
    assert len(rows) == len(uv)
    csv = tmp_path / "nodes.csv"
    csv.write_text("u_mm,v_mm,x_mm,y_mm,z_mm\n" + "".join(",".join(repr(float(v)) for v in row) + "\n"
                                                          for row in rows))
    inp = FitInputs(measurement_path=str(csv), mold_path=str(mold), sigma0_range_pa=(110.0, 440.0),
                    hardening_range_pa=(500.0, 2000.0), sigma0_steps=3, hardening_steps=3, refine_steps=0,
                    workers=2, cache_dir=str(tmp_path / "cache"), **CONE)
    res = fit_material(inp)
    assert (res.best["sigma0_pa"], res.best["hardening_pa"]) == pytest.approx(truth)
    assert res.best["rms_error_mm"] < 1e-6
    err = np.asarray(res.stages[0]["error_mm"], dtype=float)[0]
    # the measurement tells the parameters apart: every other point is off by a visible amount
    others = np.delete(err.ravel(), 4)
    assert np.all(others > 1e-3), err


def test_dask_local_cluster_gives_the_same_errors(tmp_path):
    distributed = pytest.importorskip("distributed")
    csv = _inflation_csv(tmp_path / "bubble.csv", 220.0, 1000.0)
    kw = dict(sigma0_range_pa=(110.0, 440.0), hardening_range_pa=(500.0, 2000.0), sigma0_steps=2,
              hardening_steps=2, refine_steps=0)
    local = fit_material(_inflation_inputs(csv, tmp_path, cache_dir=str(tmp_path / "cache_local"), **kw))
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as lc:
        inp = _inflation_inputs(csv, tmp_path, cache_dir=str(tmp_path / "cache_dask"), scheduler=lc.scheduler_address,
                                **kw)
        data = run_fit_material(inp, tmp_path / "out")
        # grid nodes through Dask: the mold is shipped to the workers as bytes
        mold = molds.write_stl(molds.truncated_cone_solid(segments=48), tmp_path / "cone.stl")
        nodes = tmp_path / "nodes.csv"
        nodes.write_text("u_mm,v_mm,x_mm,y_mm,z_mm\n0,0,0,0,30.5\n20,0,20,0,12\n")
        g = fit_material(FitInputs(measurement_path=str(nodes), mold_path=str(mold), sigma0_range_pa=(220.0, 220.0),
                                   hardening_range_pa=(1000.0, 1000.0), sigma0_steps=1, hardening_steps=1,
                                   refine_steps=0, scheduler=lc.scheduler_address, cache_dir=None, **CONE))
    assert data["runs"]["executor"] == "dask" and data["runs"]["new"] == 4 and data["runs"]["workers"] == 1
    dask_runs = json.loads((tmp_path / "out" / "fit.json").read_text())["runs"]
    e_local = [r["error_mm"] for r in local.runs]
    e_dask = [r["error_mm"] for r in dask_runs]
    assert e_dask == pytest.approx(e_local, rel=1e-12, abs=1e-12)
    assert data["best"]["sigma0_pa"] == pytest.approx(local.best["sigma0_pa"])
    assert g.runs[0]["ok"] and math.isfinite(g.best["rms_error_mm"])


def _cache_state(cache: Path) -> dict:
    return {p.name: p.stat().st_mtime_ns for p in cache.glob("*.json")}


def test_resume_does_no_new_runs(tmp_path):
    csv = _inflation_csv(tmp_path / "bubble.csv", 220.0, 1000.0)
    kw = dict(sigma0_range_pa=(55.0, 880.0), hardening_range_pa=(250.0, 4000.0), sigma0_steps=4,
              hardening_steps=4, refine_steps=3)
    cache = tmp_path / "cache"
    # an interrupted fit: cancelled once a few runs are cached; nothing in the output folder
    with pytest.raises(Cancelled):
        run_fit_material(_inflation_inputs(csv, tmp_path, **kw), tmp_path / "out",
                         cancel=lambda: len(list(cache.glob("*.json"))) >= 3)
    assert not (tmp_path / "out").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".out")]
    partial = _cache_state(cache)
    assert len(partial) >= 3
    # resumed: the cached runs are not redone
    first = run_fit_material(_inflation_inputs(csv, tmp_path, **kw), tmp_path / "out")
    assert first["runs"]["from_cache"] >= len(partial)
    assert first["runs"]["new"] == first["runs"]["total"] - first["runs"]["from_cache"]
    full = _cache_state(cache)
    assert all(full[k] == v for k, v in partial.items())
    # repeated: no new run at all, the same answer
    second = run_fit_material(_inflation_inputs(csv, tmp_path, **kw), tmp_path / "out")
    assert second["runs"]["new"] == 0
    assert second["runs"]["from_cache"] == second["runs"]["total"] == first["runs"]["total"]
    assert _cache_state(cache) == full
    assert second["best"] == first["best"]
    # a different simulation setting is a different run: not taken from the cache
    other = fit_material(_inflation_inputs(csv, tmp_path, thickness_mm=1.1, **kw))
    assert other.report.data["runs"]["new"] > 0


def test_ctrl_c_on_the_command_line_stops_cleanly_and_resumes(tmp_path):
    csv = _inflation_csv(tmp_path / "bubble.csv", 220.0, 1000.0)
    args = [sys.executable, "-m", "fabsim", "fit-material", str(csv), "--out", str(tmp_path / "out"), "--grid", "12",
            "--max-area", "20", "--pressure-steps", "10", "--pressure", "100", "--workers", "2", "--quiet"]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    cache = tmp_path / "out.cache"
    t_end = time.monotonic() + 120
    while time.monotonic() < t_end and proc.poll() is None and len(list(cache.glob("*.json"))) < 2:
        time.sleep(0.05)
    assert proc.poll() is None, "the fit ended before it could be interrupted"
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == cli.EXIT_CANCELLED, err
    assert "cancelled" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".out")]
    cached = len(list(cache.glob("*.json")))
    assert cached >= 2
    assert not list(cache.glob(".*.tmp"))
    done = subprocess.run(args[:-1] + ["--json", "--grid", "3", "--refine", "0"], capture_output=True, text=True,
                          cwd=tmp_path, timeout=300)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "out" / "fit.json").is_file()
    runs = json.loads(done.stdout)["runs"]
    # σ0 22 and 2200 Pa are on both grids: the 3 x 3 grid reuses what the 12 x 12 grid finished there
    assert runs["total"] == 9 and runs["new"] + runs["from_cache"] == 9


BAD = {
    "missing_column.csv": ("pressure_pa,apex_mm\n10,1\n", "line 1", "apex_height_mm"),
    "not_a_number.csv": ("pressure_pa,apex_height_mm\n10,1.0\n20,abc\n", "line 3", "abc"),
    "empty.csv": ("", "line 1", "empty"),
    "header_only.csv": ("pressure_pa,apex_height_mm\n", "line 1", "no data"),
    "short_row.csv": ("pressure_pa,apex_height_mm\n10,1\n# a comment\n20\n", "line 4", "field"),
    "nan.csv": ("pressure_pa,apex_height_mm\n10,nan\n", "line 2", "finite"),
    "grid_missing.csv": ("u_mm,v_mm,x_mm,y_mm\n0,0,0,0\n", "line 1", "z_mm"),
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_csv_gives_one_line_naming_the_file_and_line(tmp_path, capsys, name):
    text, line, word = BAD[name]
    csv = tmp_path / name
    csv.write_text(text)
    rc = cli.main(["fit-material", str(csv), "--out", str(tmp_path / "out"), "--grid", "2", "--refine", "0"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == cli.EXIT_BAD_INPUT
    assert len(err) == 1, err
    assert str(csv) in err[0] and line in err[0] and word in err[0], err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == [name]   # no output, no cache, no temporary folder


def test_bad_grid_node_measurements(tmp_path, capsys):
    mold = molds.write_stl(molds.truncated_cone_solid(segments=48), tmp_path / "cone.stl")
    csv = tmp_path / "nodes.csv"
    csv.write_text("u_mm,v_mm,x_mm,y_mm,z_mm\n0,0,0,0,30\n70,0,60,0,0\n")
    # a node beyond the clamp opening
    rc = cli.main(["fit-material", str(csv), "--mold", str(mold), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == cli.EXIT_BAD_INPUT and len(err) == 1 and "line 3" in err[0] and str(csv) in err[0], err
    # grid nodes without the mold they were formed over
    rc = cli.main(["fit-material", str(csv), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == cli.EXIT_BAD_INPUT and len(err) == 1 and "--mold" in err[0], err
    # a missing file
    with pytest.raises(InputError, match="measurement file not found"):
        read_measurement(tmp_path / "nope.csv")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cone.stl", "nodes.csv"]


def test_locate_points_gives_the_same_material_point():
    from fabsim.sim.thermoforming.sheet_mesh import mesh_sheet

    sheet = mesh_sheet("square", 110.0, 20.0, 30.0)
    rng = np.random.default_rng(1)
    pts = rng.uniform(-55.0, 55.0, size=(500, 2))
    pts = np.vstack([pts, sheet.rest_xy[:20], [[80.0, 0.0]]])   # vertices (on edges of several triangles), outside
    tri, bary = locate_points(sheet.rest_xy, sheet.faces, pts)
    assert tri[-1] == -1 and np.all(tri[:-1] >= 0)
    rec = np.einsum("ki,kij->kj", bary[:-1], sheet.rest_xy[sheet.faces[tri[:-1]]])
    assert np.abs(rec - pts[:-1]).max() < 1e-9
    assert np.all(bary[:-1] >= 0) and np.allclose(bary[:-1].sum(axis=1), 1.0)
