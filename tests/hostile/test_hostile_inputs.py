"""Hostile inputs (issue 19): option values, resource guards, images, meshes, the
fit-material cache.

Each case runs `python -m fabsim` in a child process whose address space is capped
(a guard that lets a run through then dies of MemoryError, with a traceback, instead
of taking the machine's memory), with a temp folder of its own, and asserts: exit
code 2, one `fabsim: error:` line naming the option or file (for the guards also
the estimate and the limit), no traceback, nothing written in the working folder,
no --out, no temp folder left.
"""
from __future__ import annotations

import ast
import json
import os
import resource
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest

from tests.app.cli.test_bad_input_matrix import (check_one_error_line, cube_obj, good_texture, inflation_csv, listing)

ROOT = Path(__file__).resolve().parents[2]
# a run that got past its guard fails on this cap (MemoryError) within seconds
ADDRESS_SPACE_CAP = 8 * 2**30


def _cap_address_space():
    resource.setrlimit(resource.RLIMIT_AS, (ADDRESS_SPACE_CAP, ADDRESS_SPACE_CAP))


@pytest.fixture
def workdir(tmp_path):
    d = tmp_path / "w"
    d.mkdir()
    (tmp_path / "tmp").mkdir()
    return d


def run_fabsim(args: list[str], d: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    env = dict(os.environ, TMPDIR=str(d.parent / "tmp"), FABSIM_THREADS="1")
    return subprocess.run([sys.executable, "-m", "fabsim", *map(str, args)], cwd=d, env=env, capture_output=True,
                          text=True, timeout=timeout, preexec_fn=_cap_address_space)


def refused(args: list[str], d: Path, words: list[str], guard: bool = False) -> str:
    """Run, and check the house rule; returns the error line."""
    before = listing(d)
    r = run_fabsim(args, d)
    line = check_one_error_line(r.returncode, r.stderr, words[:1])
    for w in words[1:]:
        assert w in line, f"{line!r} does not say {w!r}"
    if guard:
        assert "about" in line and "limit" in line, f"{line!r} gives no estimate and limit"
    assert listing(d) == before, f"written: {sorted(listing(d) - before)}"
    assert not any((d.parent / "tmp").iterdir()), "a temp folder was left behind"
    return line


def _available() -> float:
    from fabsim.sim.resource_guard import available_memory_bytes

    return available_memory_bytes() or 0.0


def refused_on_this_machine(estimate_bytes: float) -> None:
    """Skip a case whose estimate would fit here (a machine with more memory runs it)."""
    from fabsim.sim.resource_guard import MEMORY_FRACTION

    if estimate_bytes <= MEMORY_FRACTION * _available():
        pytest.skip(f"{estimate_bytes / 1e9:.0f} GB fits in this machine's memory")


# --------------------------------------------------------------------------- resource guards


def _thermoform(d: Path, *extra) -> list:
    return ["thermoform", cube_obj(d / "cube.obj"), "--out", d / "out", "--quiet", "--no-preview", *extra]


def _hydrograph(d: Path, *extra) -> list:
    return ["hydrograph", cube_obj(d / "cube.obj"), "--out", d / "out", "--no-preview", "--quiet", *extra]


GUARDS = {
    # id: (argv builder, words the line must hold, bytes the estimate is at least, if it is under the count limit)
    "thermoform --max-area 1e-4": (lambda d: _thermoform(d, "--max-area", "1e-4"), ["--max-area", "sheet mesh"], 9e11),
    "thermoform --max-area 5e-05": (lambda d: _thermoform(d, "--max-area", "5e-05"), ["--max-area"], 1.9e12),
    "thermoform --work-area 1e6": (lambda d: _thermoform(d, "--work-area", "1e6"), ["--work-area", "32-bit"], None),
    "thermoform --sdf-voxel 1e-3": (lambda d: _thermoform(d, "--sdf-voxel", "1e-3"), ["--sdf-voxel", "voxels"], None),
    "thermoform --thickness 1e6": (lambda d: _thermoform(d, "--thickness", "1e6"), ["--thickness", "voxels"], None),
    "thermoform --sheet-size 1e5": (lambda d: _thermoform(d, "--sheet-size", "1e5", "--texture", good_texture(d)),
                                    ["--sheet-size", "pattern"], None),
    "thermoform --dpi 2400": (lambda d: _thermoform(d, "--dpi", "2400", "--texture", good_texture(d)),
                              ["--dpi 2400", "pattern"], 7e10),
    "thermoform --no-mold --sheet-size 1e5": (
        lambda d: ["thermoform", "--no-mold", "--sheet-size", "1e5", "--out", d / "out", "--quiet"],
        ["--sheet-size", "sheet mesh"], None),
    "hydrograph --track-spacing 1e-3": (lambda d: _hydrograph(d, "--track-spacing", "1e-3"),
                                        ["--track-spacing", "particles"], None),
    "hydrograph --contour-edge 1e-4": (lambda d: _hydrograph(d, "--contour-edge", "1e-4"),
                                       ["--contour-edge", "film mesh"], 2e11),
    "hydrograph --film-size 1e9x1e9": (lambda d: _hydrograph(d, "--film-size", "1e9x1e9"), ["--film-size"], None),
    "hydrograph --max-area 1e-6": (lambda d: _hydrograph(d, "--max-area", "1e-6"), ["--max-area"], None),
    "hydrograph --dpi 2400": (lambda d: _hydrograph(d, "--dpi", "2400"), ["--dpi 2400", "pattern"], 1e11),
    "hydrograph --directions --track-spacing 1e-3": (
        lambda d: _hydrograph(d, "--directions", "0,0,-1;1,0,-1", "--track-spacing", "1e-3"), ["--track-spacing"],
        None),
    "droplets --edge-length 1e-4": (lambda d: ["droplets", "sessile", "--edge-length", "1e-4", "--out", d / "out"],
                                    ["--edge-length", "drop surface"], None),
    "droplets faucet --column-length 1e9": (
        lambda d: ["droplets", "faucet", "--column-length", "1e9", "--out", d / "out"], ["--column-length"], None),
    "fit-material --grid 100000": (
        lambda d: ["fit-material", inflation_csv(d), "--out", d / "out", "--grid", "100000", "--workers", "1"],
        ["--grid 100000,100000", "runs"], 1e13),
}


@pytest.mark.parametrize("case", list(GUARDS))
def test_resource_guard(case, workdir):
    argv, words, at_least = GUARDS[case]
    if at_least is not None:
        refused_on_this_machine(at_least)
    line = refused(argv(workdir), workdir, words, guard=True)
    assert "available" in line or "32-bit" in line


def test_guard_message_gives_estimate_and_limit():
    from fabsim.sim.errors import InputError
    from fabsim.sim.resource_guard import Need, check

    need = Need("the sheet mesh (--max-area 0.0001 mm² over --work-area 110 mm)", 2.42e8, "triangles", 4000)
    with pytest.raises(InputError) as e:
        check([need], available=16e9)
    assert e.value.one_line() == ("the sheet mesh (--max-area 0.0001 mm² over --work-area 110 mm) would need about "
                                  "968 GB of memory for about 2.4e+08 triangles, over the limit of 12 GB (75% of "
                                  "the 16 GB available)")
    check([need], available=2e12)  # fits on a larger machine


def test_defaults_and_bench_pass_the_guards():
    """The guards refuse what would not fit; the defaults, the demo and the bench's
    settings fit in an 8 GB machine's memory."""
    from fabsim.app.cli.thermoform import demo_inputs
    from fabsim.sim.bench.thermoforming import CASES, config_for
    from fabsim.sim.droplets import simulation
    from fabsim.sim.droplets.inputs import DropletInputs
    from fabsim.sim.hydrographics.inputs import HydrographInputs
    from fabsim.sim.resource_guard import check
    from fabsim.sim.thermoforming.fit_material import FitInputs, grid_need
    from fabsim.sim.thermoforming.inputs import ThermoformInputs

    small = 8e9
    check(demo_inputs().resource_needs(mold_top_mm=30.0), available=small)
    check(ThermoformInputs(mold_path="m.obj").resource_needs(mold_top_mm=100.0), available=small)
    check(ThermoformInputs(no_mold=True, sheet_shape="circle").resource_needs(), available=small)
    check(HydrographInputs(model_path="m.obj").resource_needs(), available=small)
    check(HydrographInputs(model_path="m.obj", film_size_mm=(297.0, 420.0)).resource_needs(), available=small)
    for scene in simulation.SCENES:
        inp = DropletInputs(scene=scene)
        check([simulation.surface_need(inp, simulation._validate(inp))], available=small)
    check([grid_need(FitInputs(measurement_path="m.csv"), 400)], available=small)
    # the bench's finest levels (sim/bench): thermoforming 1 mm² at 300 DPI, the
    # hydrographics sphere at 0.25 mm edges and 6.25 mm², drops at 0.05 mm
    assert min(min(config_for(False, CASES).hemisphere_areas), config_for(False, CASES).real_molds_area) == 1.0
    check(ThermoformInputs(mold_path="m.obj", max_area_mm2=1.0, texture_path="t.png").resource_needs(60.0),
          available=small)
    check(HydrographInputs(model_path="m.obj", contour_edge_mm=0.25, max_area_mm2=6.25, dpi=300).resource_needs(),
          available=small)
    inp = DropletInputs(scene="shrinking-sphere", edge_length=0.05)
    check([simulation.surface_need(inp, simulation._validate(inp))], available=small)


# --------------------------------------------------------------------------- numbers in switch strings


def test_plain_decimal_never_writes_an_exponent():
    from fabsim.sim.options import plain_decimal

    assert plain_decimal(5e-05) == "0.00005"
    assert plain_decimal(1e20) == "100000000000000000000"
    assert plain_decimal(2.0) == "2" and plain_decimal(30) == "30"
    assert float(plain_decimal(1.2345678901234567e-7)) == 1.2345678901234567e-7
    with pytest.raises(ValueError):
        plain_decimal(float("inf"))


@pytest.mark.parametrize("area", [5e-05, 1e-3])
def test_sheet_mesh_keeps_a_small_max_area(area):
    """Triangle read `a5e-05` as area 5 (and `e` as a switch): 5 mm² triangles on a
    1 mm sheet, without a word."""
    from fabsim.sim.thermoforming.sheet_mesh import mesh_sheet, triangle_areas_mm2

    sheet = mesh_sheet("square", 0.5, area)
    areas = np.abs(triangle_areas_mm2(sheet.rest_xy, sheet.faces))
    assert areas.max() <= area * (1 + 1e-9)
    assert len(sheet.faces) >= 0.25 / area


def test_sheet_mesh_with_a_huge_max_area_is_coarse():
    """`a1e+20` was area 1 then switch `e`: a 10 mm sheet in 200 triangles instead of 2."""
    from fabsim.sim.thermoforming.sheet_mesh import mesh_sheet

    assert len(mesh_sheet("square", 10.0, 1e20).faces) <= 8


@pytest.mark.parametrize("area,at_most,at_least", [(5e-05, 5e-05, 1000), (1e20, None, 1)])
def test_film_mesh_reads_its_max_area(area, at_most, at_least):
    from fabsim.sim.hydrographics.film import FilmFrame, mesh_film_domain

    outline = FilmFrame("rect", 0.4, 0.4).outline(spacing_mm=0.1)
    m = mesh_film_domain(outline, [], max_area_mm2=area)
    p = m.V2[m.F]
    a = 0.5 * np.abs((p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1])
                     - (p[:, 1, 1] - p[:, 0, 1]) * (p[:, 2, 0] - p[:, 0, 0]))
    assert len(m.F) >= at_least
    if at_most is not None:
        assert a.max() <= at_most * (1 + 1e-9)
    else:
        assert len(m.F) <= 64  # the outline's 16 points, no refinement


def test_gcode_numbers_are_fixed_point():
    """G-code has no exponents: a move of 5e-05 mm or a feed of 1e-4 mm/min reaches the
    controller (the emulator, over a pseudo-terminal) in fixed point."""
    import re

    from fabsim.devices.common import SimClock
    from fabsim.devices.grbl import GrblStage
    from fabsim.devices.grbl_emulator import GrblEmulator

    clock = SimClock(100.0)
    emu = GrblEmulator(clock=clock).start()
    stage = GrblStage(emu.port, clock=clock, timeout_s=0.5)
    try:
        stage.connect(banner_wait_s=0.05)
        stage.home()
        for v in (-5e-05, -1e-9, -7e-7):
            stage.move_z(v, 600.0)
            stage.jog(v, 2e-5 * 1e7)
    finally:
        stage.close()
        emu.stop()
    moves = [line for _, line in emu.received if line.startswith(("G21", "$J="))]
    assert len(moves) == 6, moves
    assert all(re.fullmatch(r"[$J=G0-9 .]*Z-?\d+\.\d+ F\d+\.\d+", ln) for ln in moves), moves


# --------------------------------------------------------------------------- images


def _png_header_only(path: Path, width: int, height: int) -> Path:
    """A PNG that declares width x height RGB pixels and holds a few bytes of them
    (the header is all a check before decoding may read)."""
    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0" * 4096))
                     + chunk(b"IEND", b""))
    return path


def _jpeg_declaring(path: Path, width: int, height: int) -> Path:
    """An 8x8 JPEG whose frame header (SOF0) declares width x height."""
    from PIL import Image

    Image.fromarray(np.full((8, 8, 3), 99, np.uint8)).save(path, format="JPEG")
    data = bytearray(path.read_bytes())
    i = data.index(b"\xff\xc0")
    data[i + 5:i + 9] = struct.pack(">HH", height, width)
    path.write_bytes(bytes(data))
    return path


IMAGES = {
    # a 140 KB PNG declaring 12000 x 12000 took 3.9 GB; above 2x PIL's own limit it raised DecompressionBombError
    "png 12000x12000": lambda d: _png_header_only(d / "big.png", 12000, 12000),
    "png 20000x20000": lambda d: _png_header_only(d / "bomb.png", 20000, 20000),
    "jpeg 12000x12000": lambda d: _jpeg_declaring(d / "big.jpg", 12000, 12000),
    "jpeg 30000x30000": lambda d: _jpeg_declaring(d / "bomb.jpg", 30000, 30000),
}


@pytest.mark.parametrize("command", ["thermoform", "hydrograph"])
@pytest.mark.parametrize("kind", list(IMAGES))
def test_huge_texture(kind, command, workdir):
    tex = IMAGES[kind](workdir)
    argv = (_thermoform if command == "thermoform" else _hydrograph)(workdir, "--texture", tex)
    refused(argv, workdir, [tex.name, "8192 x 8192", "Mpx"])


@pytest.mark.parametrize("kind", ["png 12000x12000", "jpeg 30000x30000"])
def test_huge_mtl_texture(kind, workdir):
    """A material's map_Kd is checked the same way, before the reader decodes it."""
    tex = IMAGES[kind](workdir)
    (workdir / "painted.mtl").write_text(f"newmtl paint\nmap_Kd {tex.name}\n")
    v = [(20 * (x - 0.5), 20 * (y - 0.5), 20 * z) for x, y, z in
         [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)]]
    f = [(0, 2, 1), (0, 3, 2), (4, 5, 6), (4, 6, 7), (0, 1, 5), (0, 5, 4),
         (3, 7, 6), (3, 6, 2), (0, 4, 7), (0, 7, 3), (1, 2, 6), (1, 6, 5)]
    lines = ["mtllib painted.mtl", "usemtl paint"] + [f"v {a} {b} {c}" for a, b, c in v]
    lines += [f"vt {(a / 20 + 0.5) % 1} {(b / 20 + 0.5) % 1}" for a, b, _ in v]
    lines += ["f " + " ".join(f"{i + 1}/{i + 1}" for i in t) for t in f]
    model = workdir / "painted.obj"
    model.write_text("\n".join(lines) + "\n")
    refused(["thermoform", model, "--out", workdir / "out", "--quiet"], workdir, [tex.name, "8192 x 8192"])


def test_texture_limit_is_inclusive(tmp_path):
    """8192 x 8192 is allowed, one row more is not; a small texture still reads."""
    from PIL import Image

    from fabsim.sim.errors import InputError
    from fabsim.sim.model_io import read_texture
    from fabsim.sim.resource_guard import image_pixels_ok

    image_pixels_ok("t.png", 8192, 8192)
    with pytest.raises(InputError, match="8192 x 8193 pixels"):
        image_pixels_ok("t.png", 8192, 8193)
    p = tmp_path / "strip.png"
    Image.fromarray(np.zeros((2, 1024, 3), np.uint8)).save(p)
    assert read_texture(p).shape == (2, 1024, 3)


# --------------------------------------------------------------------------- meshes


def _cube_lines(extra_v: list[str] = (), faces: list[str] | None = None) -> str:
    v = [f"v {20 * (x - 0.5)} {20 * (y - 0.5)} {20 * z}" for x, y, z in
         [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)]]
    f = faces or [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in
                  [(0, 2, 1), (0, 3, 2), (4, 5, 6), (4, 6, 7), (0, 1, 5), (0, 5, 4),
                   (3, 7, 6), (3, 6, 2), (0, 4, 7), (0, 7, 3), (1, 2, 6), (1, 6, 5)]]
    return "\n".join(v + list(extra_v) + f) + "\n"


def _obj_face_out_of_range(d: Path) -> Path:
    p = d / "bad_index.obj"
    text = _cube_lines()
    p.write_text(text.replace("f 2 7 6", "f 2 7 99"))
    return p


def _ply_face_out_of_range(d: Path) -> Path:
    """The reader takes a PLY face index past the vertices without a word."""
    v = [(20 * (x - 0.5), 20 * (y - 0.5), 20 * z) for x, y, z in
         [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)]]
    f = [(0, 2, 1), (0, 3, 2), (4, 5, 6), (4, 6, 7), (0, 1, 5), (0, 5, 4),
         (3, 7, 6), (3, 6, 2), (0, 4, 7), (0, 7, 3), (1, 2, 6), (1, 6, 99)]
    p = d / "bad_index.ply"
    p.write_text("ply\nformat ascii 1.0\nelement vertex 8\nproperty float x\nproperty float y\nproperty float z\n"
                 "element face 12\nproperty list uchar int vertex_indices\nend_header\n"
                 + "".join(f"{a} {b} {c}\n" for a, b, c in v) + "".join(f"3 {a} {b} {c}\n" for a, b, c in f))
    return p


def _obj_huge_vertex(d: Path) -> Path:
    p = d / "huge_vertex.obj"
    p.write_text(_cube_lines().replace("v 10.0 10.0 20", "v 1e308 10.0 20", 1))
    return p


def _ply_declaring(d: Path) -> Path:
    p = d / "liar.ply"
    p.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 8\nproperty float x\nproperty float y\n"
                  b"property float z\nelement face 1000000000\nproperty list uchar int vertex_indices\nend_header\n"
                  + np.zeros(24, np.float32).tobytes() + b"\x03" + np.array([0, 1, 2], np.int32).tobytes())
    return p


def _ascii_ply_declaring(d: Path) -> Path:
    p = d / "liar_ascii.ply"
    p.write_text("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
                 "element face 1000000000\nproperty list uchar int vertex_indices\nend_header\n"
                 "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")
    return p


def _stl_declaring(d: Path) -> Path:
    p = d / "liar.stl"
    p.write_bytes(b"\0" * 80 + struct.pack("<I", 1_000_000_000) + b"\0" * 50)
    return p


def _off_declaring(d: Path) -> Path:
    p = d / "liar.off"
    p.write_text("OFF\n3 1000000000 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")
    return p


MESHES = {
    "obj face index out of range": (_obj_face_out_of_range, None),
    "ply face index out of range": (_ply_face_out_of_range, "vertices that do not exist"),
    "obj vertex 1e308": (_obj_huge_vertex, "too large"),
    "binary ply declaring 1e9 faces": (_ply_declaring, "truncated"),
    "ascii ply declaring 1e9 faces": (_ascii_ply_declaring, "truncated"),
    "stl declaring 1e9 triangles": (_stl_declaring, "truncated"),
    "off declaring 1e9 faces": (_off_declaring, "truncated"),
}


@pytest.mark.parametrize("command", ["thermoform", "hydrograph", "droplets"])
@pytest.mark.parametrize("kind", list(MESHES))
def test_hostile_mesh(kind, command, workdir):
    make, word = MESHES[kind]
    model = make(workdir)
    argv = {"thermoform": ["thermoform", model, "--out", workdir / "out", "--quiet"],
            "hydrograph": ["hydrograph", model, "--out", workdir / "out", "--quiet"],
            "droplets": ["droplets", "drop-on-model", "--model", model, "--out", workdir / "out"]}[command]
    line = refused(argv, workdir, [model.name])
    if word:
        assert word in line and (word != "truncated" or "1000000000" in line), line


def _two_crossing_cubes(d: Path) -> Path:
    """Two 20 mm cubes, the second shifted by 10 mm: one file, two closed surfaces through each other."""
    corners = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)]
    tris = [(0, 2, 1), (0, 3, 2), (4, 5, 6), (4, 6, 7), (0, 1, 5), (0, 5, 4),
            (3, 7, 6), (3, 6, 2), (0, 4, 7), (0, 7, 3), (1, 2, 6), (1, 6, 5)]
    lines = []
    for k, shift in enumerate((0.0, 10.0)):
        lines += [f"v {20 * x - 10 + shift} {20 * y - 10 + shift / 2} {20 * z + shift / 3}" for x, y, z in corners]
        lines += [f"f {8 * k + a + 1} {8 * k + b + 1} {8 * k + c + 1}" for a, b, c in tris]
    p = d / "crossing.obj"
    p.write_text("\n".join(lines) + "\n")
    return p


def test_self_intersecting_mold_is_warned(workdir):
    from fabsim.sim.model_io import load_mold

    crossing = load_mold(_two_crossing_cubes(workdir))
    assert any("crosses itself" in w for w in crossing.warnings), crossing.warnings
    assert not any("crosses itself" in w for w in load_mold(cube_obj(workdir / "cube.obj")).warnings)


def test_self_intersection_check_on_the_bundled_models():
    """No false alarm on real molds (welded UV seams, capped bases)."""
    from fabsim.resources import model_path
    from fabsim.sim.model_io import load_mold

    for folder, name, scale in (("spot", "spot_triangulated.obj", 60.0), ("earth", "earth_north_dome.obj", 30.0)):
        m = load_mold(model_path(folder, name), scale=scale)
        assert not any("crosses itself" in w for w in m.warnings), (name, m.warnings)


# --------------------------------------------------------------------------- the fit-material cache


def _fit(d: Path, out: str, cache: Path) -> subprocess.CompletedProcess:
    return run_fabsim(["fit-material", inflation_csv(d), "--out", d / out, "--grid", "1", "--refine", "0",
                       "--workers", "1", "--max-area", "50", "--pressure-steps", "4", "--cache", cache, "--quiet"], d)


def _entry_variants(entry: dict) -> dict:
    obs = entry["observable"]
    return {
        "a list": [entry],
        "a string": "cached",
        "no observable": {k: v for k, v in entry.items() if k != "observable"},
        "observable a list": {**entry, "observable": [1, 2]},
        "short curve": {**entry, "observable": {**obs, "apex_height_mm": obs["apex_height_mm"][:1]}},
        "text in the curve": {**entry, "observable": {**obs, "pressure_pa": ["x"] * len(obs["pressure_pa"])}},
        "other params": {**entry, "params": {**entry["params"], "sigma0_pa": 1.0}},
        "ok a string": {**entry, "ok": "yes"},
        "no key": {k: v for k, v in entry.items() if k != "key"},
    }


def test_fit_cache_entries_of_the_wrong_shape_are_redone(workdir):
    """A cache entry is used only when it is this run's, with the shape this run needs:
    an entry of the wrong shape gave a traceback; it is now redone (as a damaged one)."""
    cache = workdir / "cache"
    first = _fit(workdir, "out0", cache)
    assert first.returncode == 0, first.stderr
    (entry_file,) = cache.glob("*.json")
    good = json.loads(entry_file.read_text())
    for n, (name, bad) in enumerate(_entry_variants(good).items()):
        entry_file.write_text(json.dumps(bad))
        r = _fit(workdir, f"out{n + 1}", cache)
        assert r.returncode == 0 and "Traceback" not in r.stderr, (name, r.stderr)
        runs = json.loads((workdir / f"out{n + 1}" / "report.json").read_text())["runs"]
        assert runs["new"] == 1 and runs["from_cache"] == 0, (name, runs)
    entry_file.write_text(json.dumps(good))
    r = _fit(workdir, "out_again", cache)
    assert json.loads((workdir / "out_again" / "report.json").read_text())["runs"]["from_cache"] == 1, r.stderr


def test_fit_cache_entry_of_other_measurement_nodes_is_not_used(workdir):
    from fabsim.sim.thermoforming.fit_material import cached_run_fits

    task = {"kind": "grid", "params": {"sigma0_pa": 1.0, "hardening_pa": 2.0, "youngs_mpa": 3.0},
            "nodes_uv_mm": [[0.0, 0.0], [1.0, 1.0]]}
    entry = {"key": "k", "params": dict(task["params"]), "ok": True, "observable": {"nodes_xyz_mm": [[0, 0, 1]] * 2}}
    assert cached_run_fits(entry, "k", task)
    assert not cached_run_fits(entry, "other", task)
    assert not cached_run_fits({**entry, "observable": {"nodes_xyz_mm": [[0, 0, 1]] * 3}}, "k", task)
    assert not cached_run_fits({**entry, "observable": {"nodes_xyz_mm": [[0, 0]] * 2}}, "k", task)
    assert not cached_run_fits({**entry, "observable": {"nodes_xyz_mm": [[0, 0, float("nan")]] * 2}}, "k", task)


# --------------------------------------------------------------------------- option names in messages


def _parser_options() -> set[str]:
    import argparse

    from fabsim.app.cli.main import build_parser

    found: set[str] = set()

    def walk(p: argparse.ArgumentParser) -> None:
        for a in p._actions:
            found.update(s for s in a.option_strings if s.startswith("--"))
            if isinstance(a, argparse._SubParsersAction):
                for sub in a.choices.values():
                    walk(sub)

    walk(build_parser())
    return found


def _message_parts(node: ast.AST):
    """The literal text of an error message (str constants and an f-string's constant parts),
    and whether an option name is put together at run time ('--' then a formatted value)."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        yield node.value, False
    elif isinstance(node, ast.JoinedStr):
        parts = node.values
        for i, v in enumerate(parts):
            if isinstance(v, ast.Constant) and isinstance(v.value, str):
                glued = v.value.endswith("--") and i + 1 < len(parts) and isinstance(parts[i + 1], ast.FormattedValue)
                yield v.value, glued
    elif isinstance(node, ast.BinOp):
        for side in (node.left, node.right):
            yield from _message_parts(side)


def test_error_messages_name_options_that_exist():
    """Every `--option` an InputError (or DeviceError, argparse type error) message names
    is one the command line has; no message glues an option name together from a field name
    (that gave `--max-area-mm2`; sim/options.option_name says it)."""
    import re

    options = _parser_options()
    wrong, glued = [], []
    for folder in ("sim", "app", "devices"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            tree = ast.parse(path.read_text())
            for node in ast.walk(tree):
                if not (isinstance(node, ast.Call) and getattr(node.func, "id", getattr(node.func, "attr", ""))
                        in ("InputError", "DeviceError", "ArgumentTypeError", "FabsimError", "SolverError")):
                    continue
                for arg in node.args:
                    for text, is_glued in _message_parts(arg):
                        if is_glued:
                            glued.append(f"{path.relative_to(ROOT)}:{node.lineno}")
                        for opt in re.findall(r"(?<![\w-])--[a-z][a-z0-9-]*[a-z0-9]", text):
                            if opt not in options:
                                wrong.append(f"{path.relative_to(ROOT)}:{node.lineno} {opt}")
    assert not glued, "option names built from field names: " + ", ".join(glued)
    assert not wrong, "messages name options no parser has: " + ", ".join(wrong)
