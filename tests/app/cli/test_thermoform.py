"""`fabsim thermoform` through the real command line (a subprocess).

Bad input: exit code 2, exactly one line on stderr naming the file at fault,
and nothing written: no output folder, no temporary sibling folder.
A good run: report.json with the documented keys and a 300 DPI pattern.png.
"""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fabsim.sim.outputs import RESULT_MANIFEST
from tests import molds

TIMEOUT_S = 600


def _run(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "fabsim", "thermoform", *args], cwd=cwd, capture_output=True,
                          text=True, timeout=TIMEOUT_S)


@pytest.fixture()
def dirs(tmp_path):
    src = tmp_path / "in"
    outs = tmp_path / "outs"
    cwd = tmp_path / "cwd"
    for d in (src, outs, cwd):
        d.mkdir()
    return src, outs, cwd


def _write_nan_obj(path: Path) -> Path:
    # a closed tetrahedron, one of its vertices NaN
    path.write_text("v 0 0 0\nv 20 0 0\nv 0 20 0\nv 5 5 nan\n"
                    "f 1 3 2\nf 1 2 4\nf 2 3 4\nf 3 1 4\n")
    return path


def _bad_inputs(src: Path) -> dict:
    """name -> (argv after 'thermoform' minus --out, the file stderr must name)."""
    cases = {}
    empty = src / "empty_mold.stl"
    empty.write_bytes(b"")
    cases["empty file"] = ([str(empty)], empty)
    text = src / "not_a_mesh.stl"
    text.write_text("this is a shopping list, not a mesh\neggs\nmilk\n")
    cases["text, not a mesh"] = ([str(text)], text)
    noise = src / "random_bytes.ply"
    noise.write_bytes(np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8).tobytes())
    cases["binary noise, not a mesh"] = ([str(noise)], noise)
    nan = _write_nan_obj(src / "nan_coords.obj")
    cases["NaN coordinates"] = ([str(nan)], nan)
    big = molds.cube(src / "too_big_cube.stl", side=120.0)
    cases["larger than the work area"] = ([str(big), "--work-area", "110"], big)
    holed = molds.hemisphere_with_top_hole(src / "hole_on_top.stl")
    cases["hole not on the base"] = ([str(holed)], holed)
    good = molds.hemisphere(src / "good_hemisphere.stl", radius=20.0)
    missing = src / "no_such_texture.png"
    cases["missing texture"] = ([str(good), "--texture", str(missing)], missing)
    return cases


CASE_NAMES = ["empty file", "text, not a mesh", "binary noise, not a mesh", "NaN coordinates",
              "larger than the work area", "hole not on the base", "missing texture"]


@pytest.mark.parametrize("case", CASE_NAMES)
def test_bad_input_one_line_exit_2_nothing_written(dirs, case):
    _check_bad_input(dirs, case, quiet=True)


def test_bad_input_one_line_without_quiet(dirs):
    """The default (progress on stderr) must still give one line for bad input:
    the progress printer may not speak before the input has been read."""
    _check_bad_input(dirs, "NaN coordinates", quiet=False)


def _check_bad_input(dirs, case: str, quiet: bool) -> None:
    src, outs, cwd = dirs
    argv, culprit = _bad_inputs(src)[case]
    out = outs / "result"
    before = sorted(p.name for p in src.iterdir())
    proc = _run(argv + ["--out", str(out)] + (["--quiet"] if quiet else []), cwd)
    assert proc.returncode == 2, f"{case}: exit {proc.returncode}\nstderr: {proc.stderr}"
    lines = proc.stderr.splitlines()
    print(f"{case}: {lines}")
    assert len(lines) == 1, f"{case}: expected exactly one stderr line, got {lines}"
    line = lines[0]
    assert line.startswith("fabsim: error: "), line
    assert culprit.name in line, f"{case}: the line does not name {culprit.name}: {line}"
    assert len(line.split(":", 3)[-1].strip()) > 5, "the problem must be said, not only the file"
    assert "Traceback" not in proc.stderr
    assert proc.stdout == ""
    # nothing written: no DIR, no temporary sibling, nothing in the working folder
    assert not out.exists()
    assert list(outs.iterdir()) == [], f"left behind: {list(outs.iterdir())}"
    assert list(cwd.iterdir()) == [], f"left behind in cwd: {list(cwd.iterdir())}"
    assert sorted(p.name for p in src.iterdir()) == before


def test_bad_input_keeps_an_earlier_result(dirs):
    """A failed run never touches an existing DIR."""
    src, outs, cwd = dirs
    out = outs / "result"
    out.mkdir()
    (out / "report.json").write_text('{"earlier": true}')
    argv, _ = _bad_inputs(src)["NaN coordinates"]
    proc = _run(argv + ["--out", str(out), "--quiet"], cwd)
    assert proc.returncode == 2
    assert sorted(p.name for p in outs.iterdir()) == ["result"]
    assert sorted(p.name for p in out.iterdir()) == ["report.json"]
    assert json.loads((out / "report.json").read_text()) == {"earlier": True}


def test_open_base_on_the_bed_runs_and_writes_a_complete_report(dirs):
    """A hemisphere shell with no base (its one hole on the bed) is capped and
    formed; the small elastic run writes the documented report and a 300 DPI print."""
    from PIL import Image

    import fabsim

    src, outs, cwd = dirs
    shell = molds.hemisphere_shell_open_base(src / "open_base_shell.stl", radius=15.0)
    tex = molds.checker_texture(src / "checker.png")
    out = outs / "result"
    proc = _run([str(shell), "--texture", str(tex), "--out", str(out), "--max-area", "8", "--yield-stress", "inf",
                 "--load-step", "4", "--pressure", "20000", "--pressure-steps", "4", "--hold-steps", "2",
                 "--no-preview", "--quiet"], cwd)
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in outs.iterdir()) == ["result"], "a temporary folder was left behind"
    rep = json.loads((out / "report.json").read_text())
    for key in ("pipeline", "version", "inputs", "timings_s", "mesh", "operators", "error", "warnings", "ok"):
        assert key in rep, f"report.json lacks '{key}'"
    assert rep["pipeline"] == "thermoform"
    assert rep["version"] == fabsim.__version__
    assert rep["ok"] is True
    assert isinstance(rep["warnings"], list)
    inp = rep["inputs"]
    assert inp["max_area_mm2"] == 8.0
    # JSON has no inf: the report writes the elastic switch (yield stress inf) as null
    assert inp["yield_stress_pa"] is None or math.isinf(inp["yield_stress_pa"])
    assert inp["dpi"] == 300 and inp["preview"] is False
    assert Path(inp["mold_path"]).name == shell.name
    t = rep["timings_s"]
    assert "total" in t and t["total"] > 0
    assert len(t) >= 3, f"timings_s needs one entry per stage: {t}"
    assert all(isinstance(v, (int, float)) and v >= 0 for v in t.values())
    assert sum(v for k, v in t.items() if k in ("load", "mesh_sheet", "sdf", "write")) <= t["total"] + 1e-6
    m = rep["mesh"]
    assert m["sheet_vertices"] > 0 and m["sheet_faces"] > 0 and m["mold_faces"] > 0
    assert m["sheet_max_area_mm2"] <= 8.0 + 1e-9
    assert m["mold_capped_base_loops"] == 1, "the open base should have been capped"
    ops = rep["operators"]
    assert set(ops) >= {"used", "left_out"}
    assert "membrane_elastic" in ops["used"] and "mold_contact" in ops["used"]
    assert "print_pattern" in ops["used"]
    assert "plasticity" in ops["left_out"] and "bending" in ops["left_out"]
    assert all(isinstance(why, str) and why for why in {**ops["used"], **ops["left_out"]}.values())
    err = rep["error"]
    for key in ("max_penetration_mm", "mold_coverage_above_2mm", "newton_residual_relative_max"):
        assert key in err and isinstance(err[key], (int, float)) and math.isfinite(err[key]), key
    files = set(rep.get("files", []))
    assert {"formed_sheet.ply", "pattern.png", "pattern_cmyk.tif"} <= files
    on_disk = {p.name for p in out.iterdir()}
    # the manifest of what fabsim wrote there (sim/outputs.py) comes last, after the report
    assert files | {"report.json", RESULT_MANIFEST} == on_disk, f"report lists {files}, folder has {on_disk}"
    assert "preview.png" not in on_disk
    with Image.open(out / "pattern.png") as im:
        dpi = im.info.get("dpi")
        assert dpi is not None, "pattern.png has no DPI in its metadata"
        assert dpi[0] == pytest.approx(300, abs=0.5) and dpi[1] == pytest.approx(300, abs=0.5)
        # 130 mm sheet at 300 DPI
        assert im.size[0] == im.size[1] == round(130 / 25.4 * 300)
    with Image.open(out / "pattern_cmyk.tif") as im:
        assert im.mode == "CMYK"
