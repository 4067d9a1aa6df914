"""The house rule on bad input, checked across every simulating command.

Bad input (broken, open or non-manifold meshes, NaN, wrong units, missing or
broken textures, unreadable files, devices that are not there, options out of
range) must give exit code 2 and exactly ONE line on stderr, starting
`fabsim: error: ` (`fabsim gui: error: ` for the GUI), naming the file (or the
option) at fault; no traceback, and nothing written: no --out DIR, no temporary
sibling of it, an existing DIR left as it was.

Each case must fail before any simulation: the other inputs are the smallest
valid ones (a 20 mm cube, an 8x8 texture, one grid node), so a case that is
not caught runs a simulation and fails the test on its exit code.

The commands run in this process through `fabsim.app.cli.main.main(argv)` with the
file descriptors captured (native output would show up too); `fabsim gui`
runs as a child process (it may start its own Xvfb and leave by os._exit).
"""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fabsim.sim.outputs import RESULT_MANIFEST

ERROR_LINE = re.compile(r"^fabsim( gui)?: error: \S")

# --------------------------------------------------------------------------- input files
# OBJ text written by hand: independent of the loader, and each fault is exactly
# the one named.

_CUBE_V = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)]
# outward, counter-clockwise seen from outside
_CUBE_F = [(0, 2, 1), (0, 3, 2), (4, 5, 6), (4, 6, 7), (0, 1, 5), (0, 5, 4),
           (3, 7, 6), (3, 6, 2), (0, 4, 7), (0, 7, 3), (1, 2, 6), (1, 6, 5)]


def _obj(path: Path, vertices, faces, header: str = "", uv: bool = False) -> Path:
    lines = [header] if header else []
    lines += [f"v {x!r} {y!r} {z!r}" for x, y, z in vertices]
    if uv:
        lines += [f"vt {x % 1.0!r} {y % 1.0!r}" for x, y, _ in vertices]
        lines += ["f " + " ".join(f"{i + 1}/{i + 1}" for i in f) for f in faces]
    else:
        lines += ["f " + " ".join(str(i + 1) for i in f) for f in faces]
    path.write_text("\n".join(lines) + "\n")
    return path


def _cube_v(side: float):
    return [(side * (x - 0.5), side * (y - 0.5), side * z) for x, y, z in _CUBE_V]


def cube_obj(path: Path, side: float = 20.0) -> Path:
    return _obj(path, _cube_v(side), _CUBE_F)


def make_empty(d: Path) -> Path:
    p = d / "empty.obj"
    p.write_bytes(b"")
    return p


def make_garbage_stl(d: Path) -> Path:
    p = d / "garbage.stl"
    p.write_bytes(np.random.default_rng(1).integers(0, 256, 3000, dtype=np.uint8).tobytes())
    return p


def make_garbage_obj(d: Path) -> Path:
    p = d / "garbage.obj"
    p.write_bytes(b"\x00\xff\xfe" + np.random.default_rng(2).integers(0, 256, 3000, dtype=np.uint8).tobytes())
    return p


def make_garbage_ply(d: Path) -> Path:
    p = d / "garbage.ply"
    p.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 1000000\nproperty float x\n"
                  b"end_header\n" + bytes(range(256)) * 4)
    return p


def make_nan(d: Path) -> Path:
    v = _cube_v(20.0)
    v[6] = (float("nan"), 10.0, 20.0)
    return _obj(d / "nan.obj", v, _CUBE_F)


def make_inf(d: Path) -> Path:
    v = _cube_v(20.0)
    v[6] = (float("inf"), 10.0, 20.0)
    return _obj(d / "inf.obj", v, _CUBE_F)


def make_open(d: Path) -> Path:
    """The cube without its top: a hole that is not an open base on the bed."""
    return _obj(d / "open_top.obj", _cube_v(20.0), [f for f in _CUBE_F if f not in ((4, 5, 6), (4, 6, 7))])


def make_nonmanifold(d: Path) -> Path:
    """The cube with a fin: a third face on the edge 4-5."""
    v = _cube_v(20.0) + [(0.0, -20.0, 30.0)]
    return _obj(d / "nonmanifold.obj", v, _CUBE_F + [(4, 5, 8)])


def make_degenerate(d: Path) -> Path:
    """Zero-area faces only: collinear corners and repeated corners."""
    v = [(0, 0, 0), (10, 0, 0), (20, 0, 0), (0, 10, 5)]
    return _obj(d / "degenerate.obj", v, [(0, 1, 2), (0, 0, 3), (3, 3, 3), (1, 2, 0)])


def make_duplicate(d: Path) -> Path:
    """Every face of the cube twice: four faces on every edge."""
    return _obj(d / "duplicate.obj", _cube_v(20.0), _CUBE_F + _CUBE_F)


def make_huge(d: Path) -> Path:
    """A 20 mm cube written in micrometres (read as mm): 1000x too large for the work area."""
    return cube_obj(d / "huge.obj", side=20000.0)


def make_tiny(d: Path) -> Path:
    """A 20 mm cube written in metres (read as mm): 1000x too small."""
    return cube_obj(d / "tiny.obj", side=0.02)


def make_dir(d: Path) -> Path:
    p = d / "folder.obj"
    p.mkdir()
    return p


def make_unreadable(d: Path) -> Path:
    p = cube_obj(d / "unreadable.obj")
    p.chmod(0)
    return p


def make_io_error(d: Path) -> Path:
    """A mesh name whose reading fails with EIO (a link to /proc/self/mem, which
    even root cannot read from offset 0): the unreadable file when running as root."""
    if not Path("/proc/self/mem").exists():
        pytest.skip("no /proc/self/mem to give an unreadable file")
    p = d / "io_error.obj"
    p.symlink_to("/proc/self/mem")
    return p


def make_missing(d: Path) -> Path:
    return d / "no_such_model.obj"


def make_mtl_missing_texture(d: Path) -> Path:
    """An OBJ with UVs whose material names a texture file that is not there."""
    (d / "painted.mtl").write_text("newmtl paint\nKd 1 1 1\nmap_Kd painted_texture.png\n")
    return _obj(d / "painted.obj", _cube_v(20.0), _CUBE_F, header="mtllib painted.mtl\nusemtl paint", uv=True)


def make_mtl_missing(d: Path) -> Path:
    """An OBJ naming a material library that is not there."""
    return _obj(d / "unpainted.obj", _cube_v(20.0), _CUBE_F, header="mtllib unpainted.mtl\nusemtl paint", uv=True)


def make_mtl_texture_not_image(d: Path) -> Path:
    """An OBJ whose material's texture is a text file."""
    (d / "scribbled_texture.png").write_text("not an image\n")
    (d / "scribbled.mtl").write_text("newmtl paint\nmap_Kd scribbled_texture.png\n")
    return _obj(d / "scribbled.obj", _cube_v(20.0), _CUBE_F, header="mtllib scribbled.mtl\nusemtl paint", uv=True)


def gltf_cube(d: Path, name: str = "cube", image_uri: str | None = None) -> Path:
    """The 20 mm cube as a .gltf beside its binary buffer NAME_buffer.bin (positions,
    UVs, indices), written by hand; with image_uri, a base-colour texture in that file."""
    import json

    pos = np.asarray(_cube_v(20.0), np.float32)
    uv = (pos[:, :2] / 20.0 + 0.5).astype(np.float32)
    idx = np.asarray(_CUBE_F, np.uint32).ravel()
    blob = pos.tobytes() + uv.tobytes() + idx.tobytes()
    (d / f"{name}_buffer.bin").write_bytes(blob)
    views = [(0, pos.nbytes), (pos.nbytes, uv.nbytes), (pos.nbytes + uv.nbytes, idx.nbytes)]
    g = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
         "buffers": [{"uri": f"{name}_buffer.bin", "byteLength": len(blob)}],
         "bufferViews": [{"buffer": 0, "byteOffset": o, "byteLength": n} for o, n in views],
         "accessors": [{"bufferView": 0, "componentType": 5126, "count": 8, "type": "VEC3",
                        "min": pos.min(0).tolist(), "max": pos.max(0).tolist()},
                       {"bufferView": 1, "componentType": 5126, "count": 8, "type": "VEC2"},
                       {"bufferView": 2, "componentType": 5125, "count": len(idx), "type": "SCALAR"}],
         "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1}, "indices": 2, "mode": 4}]}]}
    if image_uri is not None:
        g["images"] = [{"uri": image_uri}]
        g["textures"] = [{"source": 0}]
        g["materials"] = [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]
        g["meshes"][0]["primitives"][0]["material"] = 0
    p = d / f"{name}.gltf"
    p.write_text(json.dumps(g))
    return p


def make_gltf_missing_buffer(d: Path) -> Path:
    """A .gltf whose binary buffer file is not there."""
    p = gltf_cube(d, "unbuffered")
    (d / "unbuffered_buffer.bin").unlink()
    return p


def make_gltf_missing_image(d: Path) -> Path:
    """A .gltf whose base-colour texture file is not there."""
    return gltf_cube(d, "unpainted_gltf", image_uri="gltf_texture.png")


BAD_MESHES = {
    "empty": make_empty, "garbage-stl": make_garbage_stl, "garbage-obj": make_garbage_obj,
    "garbage-ply": make_garbage_ply, "nan": make_nan, "inf": make_inf, "open": make_open,
    "non-manifold": make_nonmanifold, "degenerate-only": make_degenerate, "duplicate-faces": make_duplicate,
    "huge-units": make_huge, "tiny-units": make_tiny, "directory": make_dir, "unreadable": make_unreadable, "io-error": make_io_error, "missing": make_missing,
    "mtl-missing-texture": make_mtl_missing_texture, "mtl-missing": make_mtl_missing,
    "mtl-texture-not-image": make_mtl_texture_not_image,
    "gltf-missing-buffer": make_gltf_missing_buffer, "gltf-missing-image": make_gltf_missing_image,
}
# the file the error must name, when it is not the model itself
NAMED_FILE = {"mtl-missing-texture": "painted_texture.png", "mtl-missing": "unpainted.mtl",
              "mtl-texture-not-image": "scribbled_texture.png", "gltf-missing-buffer": "unbuffered_buffer.bin",
              "gltf-missing-image": "gltf_texture.png"}
# what must name the problem besides the file (a word of it; lower case)
MESH_PROBLEM = {
    "empty": "empty", "nan": "nan", "inf": "infinite", "open": "not closed", "non-manifold": "non-manifold",
    "degenerate-only": "degenerate", "huge-units": "larger than", "tiny-units": "--units m", "directory": "not a file",
    "unreadable": "cannot read", "io-error": "cannot read", "missing": "not found", "mtl-missing-texture": "not found",
    "mtl-missing": "not found", "mtl-texture-not-image": "cannot read", "gltf-missing-buffer": "not found",
    "gltf-missing-image": "not found",
}


def good_texture(d: Path) -> Path:
    from PIL import Image

    p = d / "tex.png"
    Image.fromarray(np.full((8, 8, 3), 200, np.uint8)).save(p)
    return p


def bad_textures(d: Path) -> dict:
    text = d / "notes.png"
    text.write_text("this is not an image\n")
    trunc = d / "truncated.png"
    good = good_texture(d).read_bytes()
    trunc.write_bytes(good[: len(good) // 2])
    folder = d / "texdir.png"
    folder.mkdir()
    io_error = d / "io_error.png"
    io_error.symlink_to("/proc/self/mem")  # (EIO on reading, even for root)
    return {"missing-texture": d / "no_such_texture.png", "text-as-png": text, "truncated-png": trunc,
            "texture-directory": folder, "texture-io-error": io_error}


def grid_node_csv(d: Path) -> Path:
    p = d / "nodes.csv"
    p.write_text("u_mm,v_mm,x_mm,y_mm,z_mm\n0,0,0,0,20\n")
    return p


def inflation_csv(d: Path) -> Path:
    p = d / "inflation.csv"
    p.write_text("pressure_pa,apex_height_mm\n50,4\n100,9\n")
    return p


# --------------------------------------------------------------------------- commands

# every simulating command with the smallest valid options around the model
def _argv(command: str, model: Path, out: Path, d: Path) -> list[str]:
    m, o = str(model), str(out)
    if command == "thermoform":
        return ["thermoform", m, "--out", o, "--max-area", "8", "--dpi", "10", "--no-preview", "--quiet"]
    if command == "hydrograph":
        return ["hydrograph", m, "--out", o, "--dpi", "20", "--no-preview"]
    if command == "hydrograph-directions":
        return ["hydrograph", m, "--out", o, "--dpi", "20", "--no-preview", "--directions", "0,0,-1;1,0,-1"]
    if command == "hydrograph-auto":
        return ["hydrograph", m, "--out", o, "--dpi", "20", "--no-preview", "--auto-directions", "2",
                "--auto-candidates", "2"]
    if command == "droplets":
        return ["droplets", "drop-on-model", "--model", m, "--out", o, "--frames", "1", "--drops", "1"]
    if command == "fit-material":
        return ["fit-material", str(grid_node_csv(d)), "--mold", m, "--out", o, "--grid", "1", "--refine", "0",
                "--workers", "1", "--max-area", "50"]
    raise AssertionError(command)


MESH_COMMANDS = ["thermoform", "hydrograph", "hydrograph-directions", "hydrograph-auto", "droplets", "fit-material"]
TEXTURE_COMMANDS = ["thermoform", "hydrograph", "hydrograph-directions"]


def run_cli(argv: list[str], capfd) -> tuple[int, str]:
    from fabsim.app.cli.main import main

    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse leaves this way
        rc = exc.code if isinstance(exc.code, int) else 2
    out, err = capfd.readouterr()
    return rc, err


def check_one_error_line(rc: int, err: str, names: list[str], problem: str | None = None) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert "Traceback" not in err, err
    assert rc == 2, f"exit code {rc}, stderr:\n{err}"
    assert len(lines) == 1, f"expected one line on stderr, got {len(lines)}:\n{err}"
    line = lines[0]
    assert ERROR_LINE.match(line), line
    assert any(n in line for n in names), f"{line!r} names none of {names}"
    if problem is not None:
        assert problem in line.lower(), f"{line!r} does not say '{problem}'"
    return line


def listing(d: Path) -> set:
    return {str(p.relative_to(d)) for p in d.rglob("*")}


class SimulationStarted(BaseException):
    """Raised by the progress printer: the run went past loading its inputs."""


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    """A folder of its own as the working directory: whatever a run writes to a
    relative default path shows up in its listing."""
    d = tmp_path / "w"
    d.mkdir()
    monkeypatch.chdir(d)
    from fabsim import _core
    from fabsim.app.cli import main as cli

    _core.set_num_threads(1)

    def started(self, fraction, message):
        # the printer shows nothing before the inputs are loaded; anything after
        # that means the bad input was not caught up front
        if fraction > 0.0:
            raise SimulationStarted(f"the run started ({fraction:.0%}: {message}) before rejecting the input")

    monkeypatch.setattr(cli.ProgressPrinter, "__call__", started)
    return d


def _skip_unreadable_as_root(kind: str) -> None:
    if kind == "unreadable" and hasattr(os, "geteuid") and os.geteuid() == 0:
        pytest.skip("running as root: permissions do not stop root from reading the file")


def _checked_run(argv, capfd, d: Path, out: Path, names, problem=None, existing: bool = False) -> str:
    if existing:  # an earlier result: its manifest lists what fabsim wrote there
        out.mkdir()
        (out / "keep.txt").write_text("an earlier result\n")
        (out / RESULT_MANIFEST).write_text(json.dumps({"files": ["keep.txt"]}))
    before = listing(d)
    rc, err = run_cli(argv, capfd)
    line = check_one_error_line(rc, err, names, problem)
    assert listing(d) == before, f"files written: {sorted(listing(d) - before)} (removed {sorted(before - listing(d))})"
    if existing:
        assert (out / "keep.txt").read_text() == "an earlier result\n"
    return line


# --------------------------------------------------------------------------- mesh matrix


@pytest.mark.parametrize("kind", sorted(BAD_MESHES))
@pytest.mark.parametrize("command", MESH_COMMANDS)
def test_bad_mesh(command, kind, workdir, capfd):
    _skip_unreadable_as_root(kind)
    model = BAD_MESHES[kind](workdir)
    out = workdir / "out"
    argv = _argv(command, model, out, workdir)
    problem = MESH_PROBLEM.get(kind)
    if kind == "huge-units" and command.startswith("hydrograph"):
        problem = None  # larger than the film, or the motor's travel: either names the file
    names = [NAMED_FILE.get(kind, model.name)]
    _checked_run(argv, capfd, workdir, out, names, problem)


@pytest.mark.parametrize("kind", ["nan", "open", "empty"])
@pytest.mark.parametrize("command", MESH_COMMANDS)
def test_bad_mesh_leaves_existing_out_alone(command, kind, workdir, capfd):
    model = BAD_MESHES[kind](workdir)
    out = workdir / "out"
    _checked_run(_argv(command, model, out, workdir), capfd, workdir, out, [model.name], existing=True)


def test_open_base_is_no_error_for_thermoform(workdir):
    """The one hole that is not an error: an open base on the bed (scans) is capped."""
    from fabsim.sim.model_io import load_mold

    p = _obj(workdir / "open_base.obj", _cube_v(20.0), [f for f in _CUBE_F if f not in ((0, 2, 1), (0, 3, 2))])
    m = load_mold(p)
    assert m.open_base_loops == 1


def test_mtl_texture_present_is_used(workdir):
    """The counterpart of the missing-texture case: with the file there, the
    material's texture is the colour source."""
    from fabsim.sim.model_io import load_mold

    p = make_mtl_missing_texture(workdir)
    good_texture(workdir).rename(workdir / "painted_texture.png")
    m = load_mold(p)
    assert m.colour_source == "uv-texture" and m.texture.shape == (8, 8, 3)


def test_gltf_with_its_files_is_used(workdir):
    """The counterpart of the glTF cases: with buffer and image there, the cube
    loads and its texture is the colour source."""
    from fabsim.sim.model_io import load_mold

    p = make_gltf_missing_image(workdir)
    good_texture(workdir).rename(workdir / "gltf_texture.png")
    m = load_mold(p)
    assert len(m.faces) == 12 and m.colour_source == "uv-texture" and m.texture.shape == (8, 8, 3)


# --------------------------------------------------------------------------- texture matrix

TEXTURE_KINDS = ["missing-texture", "text-as-png", "truncated-png", "texture-directory", "texture-io-error"]


@pytest.mark.parametrize("kind", TEXTURE_KINDS)
@pytest.mark.parametrize("command", TEXTURE_COMMANDS)
def test_bad_texture(command, kind, workdir, capfd):
    model = cube_obj(workdir / "cube.obj")
    tex = bad_textures(workdir)[kind]
    out = workdir / "out"
    argv = _argv(command, model, out, workdir) + ["--texture", str(tex)]
    problem = {"missing-texture": "not found", "texture-directory": "folder", "texture-io-error": "cannot read"}.get(kind)
    _checked_run(argv, capfd, workdir, out, [tex.name], problem)


# --------------------------------------------------------------------------- option matrix

NAN, INF = "nan", "inf"
OPTION_CASES = {
    "thermoform": [
        ("--max-area", "-1"), ("--max-area", NAN), ("--max-area", "0"), ("--thickness", "0"),
        ("--thickness", INF), ("--sdf-voxel", INF), ("--sdf-voxel", "-2"), ("--dpi", "0"), ("--dpi", "-300"),
        ("--scale", "-1"), ("--scale", NAN), ("--scale", "0"), ("--work-area", NAN), ("--work-area", "0"),
        ("--friction", "-1"), ("--friction", NAN), ("--youngs-modulus", INF), ("--youngs-modulus", "0"),
        ("--poisson", NAN), ("--poisson", "0.7"), ("--pressure", "-5"), ("--pressure", NAN),
        ("--pressure-steps", "0"), ("--hold-steps", "-1"), ("--newton-iterations", "0"), ("--load-step", "0"),
        ("--load-step", NAN), ("--hardening", "-1"), ("--hardening", INF), ("--yield-stress", "-1"),
        ("--yield-stress", NAN), ("--contact-stiffness", "0"), ("--rotate", "nan,0,0"), ("--offset", "inf,0"),
        ("--pocket-threshold", "-1"), ("--pocket-threshold", NAN), ("--vent-diameter", "0"),
        ("--vent-diameter", NAN), ("--vent-depth", "-3"), ("--vent-channel", INF), ("--max-passes", "0"),
        ("--clamp-start", NAN), ("--clamp-start", INF), ("--clamp-end", NAN), ("--sheet-size", NAN),
        ("--clamp-end", "-5"),
        ("--threads", "0"), ("--threads", "-2"), ("--units", "furlong"), ("--linear-solver", "magic"),
        ("--dpi", "300.5"), ("--sdf-interpolation", "cubic"),
    ],
    "hydrograph": [
        ("--dip-speed", "-1"), ("--dip-speed", NAN), ("--dip-speed", "0"), ("--dip-speed", INF), ("--dpi", "0"),
        ("--thickness", "0"), ("--thickness", NAN), ("--depth-step", INF), ("--depth-step", "0"),
        ("--contour-edge", "0"), ("--contour-edge", NAN), ("--scale", "0"), ("--scale", NAN),
        ("--track-spacing", NAN), ("--track-spacing", "-1"), ("--theta-max", "200"), ("--theta-max", NAN),
        ("--max-area", "0"), ("--max-area", INF), ("--travel", "0"), ("--travel", NAN), ("--density", "-1"),
        ("--density", NAN), ("--youngs-modulus", "0"), ("--youngs-modulus", NAN), ("--poisson", NAN),
        ("--stokes-stretch-limit", NAN), ("--stokes-stretch-limit", "-1"), ("--pose", "nan,0,0,0,0,0"),
        ("--film-size", "0x0"), ("--film-size", "nanx200"), ("--film-frame", "circle:-5"),
        ("--film-frame", "circle:nan"), ("--threads", "0"), ("--film-model", "bogus"), ("--pixel-map", "pixels"),
        ("--units", "ft"), ("--film-size", "a9"),
    ],
    "hydrograph-directions": [
        ("--seam-width", "-1"), ("--seam-width", NAN), ("--seam-width", "0"), ("--seam-width", INF),
        ("--directions", "0,0,0"), ("--directions", "nan,0,-1"), ("--directions", "0,0,-1;0,0,-1"),
        ("--dip-speed", NAN), ("--dpi", "0"), ("--scale", "0"),
    ],
    "hydrograph-auto": [
        ("--auto-directions", "0"), ("--auto-directions", "-1"), ("--auto-directions", NAN),
        ("--auto-directions", "1.5"), ("--auto-candidates", "0"), ("--auto-refine", "-1"), ("--scale", "0"),
        ("--dip-speed", NAN),
    ],
    "droplets": [
        ("--dt", "0"), ("--dt", NAN), ("--dt", "-1e-3"), ("--radius", "-1"), ("--radius", NAN),
        ("--frames", "-1"), ("--frames", "0"), ("--edge-length", INF), ("--edge-length", "0"), ("--scale", "0"),
        ("--scale", NAN), ("--drops", "0"), ("--contact-angle", "200"), ("--contact-angle", NAN),
        ("--viscosity", NAN), ("--viscosity", "-1"), ("--surface-tension", "0"), ("--gravity", NAN),
        ("--damping", NAN), ("--friction", NAN), ("--steps-per-frame", "0"), ("--patch-weight", NAN),
        ("--relaxation", "-1"), ("--relaxation", NAN), ("--receding-angle", NAN), ("--contact-gain", NAN),
        ("--threads", "0"), ("--volume-correction", "lots"), ("--preconditioner", "none"), ("--seed", "x"),
        ("--pin-speed", "-1"), ("--pin-speed", NAN),
    ],
    "fit-material": [
        ("--max-area", "0"), ("--max-area", NAN), ("--grid", "0"), ("--workers", "0"), ("--pressure-steps", "0"),
        ("--sigma0-range", "0,10"), ("--hardening-range", "nan,10"), ("--thickness", NAN), ("--thickness", "0"),
        ("--youngs-modulus", "0"), ("--poisson", NAN), ("--pressure", "-1"), ("--pressure", NAN),
        ("--friction", "-1"), ("--sdf-voxel", "0"), ("--scale", "0"), ("--work-area", NAN),
        ("--hold-steps", "-1"), ("--refine", "-1"), ("--youngs-steps", "0"), ("--rotate", "0,nan,0"),
        ("--units", "furlong"), ("--grid", "3,x"), ("--threads", "2"),
    ],
}
OPTION_PARAMS = [pytest.param(c, o, v, id=f"{c}{o}={v}") for c, cases in OPTION_CASES.items() for o, v in cases]


def _with_option(argv: list[str], opt: str, value: str) -> list[str]:
    argv = list(argv)
    if opt in argv:
        i = argv.index(opt)
        argv[i + 1] = value
        return argv
    return argv + [f"{opt}={value}"]


@pytest.mark.parametrize("command,opt,value", OPTION_PARAMS)
def test_bad_option(command, opt, value, workdir, capfd):
    model = cube_obj(workdir / "cube.obj")
    out = workdir / "out"
    argv = _with_option(_argv(command, model, out, workdir), opt, value)
    _checked_run(argv, capfd, workdir, out, [opt])


@pytest.mark.parametrize("opt,value", [("--max-area", "0"), ("--pressure-steps", "0"), ("--thickness", NAN)])
def test_bad_option_free_inflation_fit(opt, value, workdir, capfd):
    out = workdir / "out"
    argv = ["fit-material", str(inflation_csv(workdir)), "--out", str(out), "--grid", "1", "--refine", "0",
            "--workers", "1", f"{opt}={value}"]
    _checked_run(argv, capfd, workdir, out, [opt])


@pytest.mark.parametrize("extra,named", [
    (["--clamp-start", "30", "--clamp-end", "40"], "--clamp-start"),  # the clamp would rise
    (["--clamp-end", "30"], "--clamp-end"),  # above the default start, the 20 mm cube's top + 5 mm
])
def test_clamp_heights_out_of_order(extra, named, workdir, capfd):
    """The clamp descends from --clamp-start onto the mold to --clamp-end (§4.3.2):
    a working height above the start is no forming process."""
    out = workdir / "out"
    argv = _argv("thermoform", cube_obj(workdir / "cube.obj"), out, workdir) + extra
    _checked_run(argv, capfd, workdir, out, [named])


@pytest.mark.parametrize("opt,value", [("--max-area", "0"), ("--pressure", NAN), ("--sheet-size", "-110"),
                                       ("--yield-stress", NAN), ("--pressure-steps", "0"), ("--clamp-end", "-5")])
def test_bad_option_no_mold(opt, value, workdir, capfd):
    out = workdir / "out"
    argv = ["thermoform", "--no-mold", "--sheet-shape", "circle", "--out", str(out), "--quiet", f"{opt}={value}"]
    _checked_run(argv, capfd, workdir, out, [opt])


# --------------------------------------------------------------------------- the other commands


@pytest.mark.parametrize("value", ["bogus", "thermoforming", ""])
def test_bench_bad_pipeline(value, workdir, capfd):
    out = workdir / "out"
    _checked_run(["bench", "--quick", "--pipeline", value, "--out", str(out)], capfd, workdir, out, ["--pipeline"])


@pytest.mark.parametrize("sub", [["status"], ["dip", "--depth", "10"], ["thermoform", "--former-port", "/dev/fabsim-no-former"]])
def test_device_port_that_does_not_exist(sub, workdir, capfd):
    port = "/dev/fabsim-no-such-port"
    argv = ["device", *sub, "--port", port, "--timeout", "0.5"]
    _checked_run(argv, capfd, workdir, workdir / "out", [port, "/dev/fabsim-no-former"])


def test_device_port_that_is_not_a_serial_device(workdir, capfd):
    port = workdir / "plain_file"
    port.write_text("")
    _checked_run(["device", "status", "--port", str(port), "--timeout", "0.5"], capfd, workdir,
                 workdir / "out", [port.name])


@pytest.mark.parametrize("opt,value", [("--timeout", "-1"), ("--timeout", NAN), ("--baud", "0"),
                                       ("--time-scale", "0"), ("--time-scale", NAN)])
def test_device_bad_connection_option(opt, value, workdir, capfd):
    _checked_run(["device", "status", "--emulate", f"{opt}={value}"], capfd, workdir, workdir / "out", [opt])


@pytest.mark.parametrize("opt,value", [("--speed", "-5"), ("--speed", NAN), ("--depth", INF), ("--hold", "-1")])
def test_device_dip_bad_option(opt, value, workdir, capfd):
    argv = ["device", "dip", "--emulate", "--depth", "10", f"{opt}={value}"]
    _checked_run(argv, capfd, workdir, workdir / "out", [opt])


def _gui_projects(d: Path) -> dict:
    garbage = d / "garbage.fabsim"
    garbage.write_bytes(np.random.default_rng(3).integers(0, 256, 2000, dtype=np.uint8).tobytes())
    empty = d / "empty.fabsim"
    empty.write_bytes(b"")
    folder = d / "folder.fabsim"
    folder.mkdir()
    import zipfile

    bad_manifest = d / "bad_manifest.fabsim"
    with zipfile.ZipFile(bad_manifest, "w") as z:
        z.writestr("manifest.json", "{not json")
    no_manifest = d / "no_manifest.fabsim"
    with zipfile.ZipFile(no_manifest, "w") as z:
        z.writestr("notes.txt", "no manifest here")
    return {"missing": d / "no_such.fabsim", "garbage": garbage, "empty": empty, "directory": folder,
            "bad-manifest": bad_manifest, "no-manifest": no_manifest}


def _run_gui_screenshot(tmp_path, d: Path, args: list[str]):
    from fabsim.app.gui.xvfb import xvfb_available

    if not (os.environ.get("DISPLAY") or xvfb_available()):
        pytest.skip("no X display and no Xvfb for `fabsim gui --screenshot`")
    env = dict(os.environ, FABSIM_GUI_STATE_DIR=str(tmp_path / "state"), FABSIM_GUI_NO_CONFIRM="1")
    env.pop("QT_QPA_PLATFORM", None)
    return subprocess.run([str(Path(sys.executable).parent / "fabsim"), "gui", "--screenshot", str(d / "shot.png"),
                           *args], cwd=d, env=env, capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("kind", ["missing", "garbage", "empty", "directory", "bad-manifest", "no-manifest"])
def test_gui_screenshot_bad_project(kind, tmp_path):
    d = tmp_path / "w"
    d.mkdir()
    project = _gui_projects(d)[kind]
    before = listing(d)
    r = _run_gui_screenshot(tmp_path, d, [str(project)])
    check_one_error_line(r.returncode, r.stderr, [project.name])
    assert listing(d) == before, sorted(listing(d) - before)


@pytest.mark.parametrize("kind", ["nan", "garbage-stl", "open", "mtl-missing-texture", "missing"])
def test_gui_screenshot_bad_model(kind, tmp_path):
    d = tmp_path / "w"
    d.mkdir()
    model = BAD_MESHES[kind](d)
    before = listing(d)
    r = _run_gui_screenshot(tmp_path, d, ["--model", str(model)])
    check_one_error_line(r.returncode, r.stderr, [NAMED_FILE.get(kind, model.name)])
    assert listing(d) == before, sorted(listing(d) - before)


@pytest.mark.parametrize("size", ["abc", "0x0", "100x", "nanxnan"])
def test_gui_screenshot_bad_size(size, tmp_path):
    d = tmp_path / "w"
    d.mkdir()
    r = _run_gui_screenshot(tmp_path, d, [f"--size={size}"])
    check_one_error_line(r.returncode, r.stderr, ["--size"])
    assert listing(d) == set()


# --------------------------------------------------------------------------- side files (profiles, poses, vents, measurements, scans)


def _side_files(d: Path) -> dict:
    text = d / "words.txt"
    text.write_text("not what was asked for\n")
    garbage = d / "garbage.bin"
    garbage.write_bytes(np.random.default_rng(4).integers(0, 256, 2000, dtype=np.uint8).tobytes())
    empty = d / "empty.json"
    empty.write_bytes(b"")
    folder = d / "folder.json"
    folder.mkdir()
    return {"missing": d / "no_such_file.json", "text": text, "garbage": garbage, "empty": empty, "directory": folder}


SIDE_FILE_OPTIONS = [
    ("thermoform", "--icc"), ("thermoform", "--vents"), ("hydrograph", "--pose-file"),
    ("hydrograph-directions", "--directions"),
]


@pytest.mark.parametrize("kind", ["missing", "text", "garbage", "empty", "directory"])
@pytest.mark.parametrize("command,opt", SIDE_FILE_OPTIONS)
def test_bad_side_file(command, opt, kind, workdir, capfd):
    model = cube_obj(workdir / "cube.obj")
    bad = _side_files(workdir)[kind]
    out = workdir / "out"
    argv = _argv(command, model, out, workdir)
    if opt == "--directions":
        argv = _with_option(argv, opt, str(bad))
    else:
        argv += [opt, str(bad)]
    _checked_run(argv, capfd, workdir, out, [bad.name])


@pytest.mark.parametrize("kind", ["missing", "text", "garbage", "empty", "directory"])
def test_fit_material_bad_measurement(kind, workdir, capfd):
    bad = _side_files(workdir)[kind]
    out = workdir / "out"
    argv = ["fit-material", str(bad), "--out", str(out), "--grid", "1", "--refine", "0", "--workers", "1"]
    _checked_run(argv, capfd, workdir, out, [bad.name])


@pytest.mark.parametrize("kind", ["missing", "text", "garbage", "empty", "directory"])
def test_device_calibrate_bad_scan(kind, workdir, capfd):
    bad = _side_files(workdir)[kind]
    bad_ply = bad.with_suffix(".ply") if kind not in ("directory",) else bad
    if bad.exists() and bad_ply != bad:
        bad.rename(bad_ply)
    model = cube_obj(workdir / "cube.obj")
    out = workdir / "out"
    argv = ["device", "calibrate", str(bad_ply), "--model", str(model), "--out", str(out), "--quiet"]
    _checked_run(argv, capfd, workdir, out, [bad_ply.name])


@pytest.mark.parametrize("kind", ["nan", "garbage-stl", "empty", "missing", "directory", "open", "non-manifold",
                                  "duplicate-faces", "tiny-units"])
def test_device_calibrate_bad_model(kind, workdir, capfd):
    """The model hydrograph would refuse (the same check: sim/model_io.load_mold) is
    refused here too, before the scan is registered against it."""
    model = BAD_MESHES[kind](workdir)
    scan = workdir / "scan.xyz"
    scan.write_text("".join(f"{x} {y} 0\n" for x in range(30) for y in range(30)))
    out = workdir / "out"
    argv = ["device", "calibrate", str(scan), "--model", str(model), "--out", str(out), "--quiet"]
    _checked_run(argv, capfd, workdir, out, [model.name], MESH_PROBLEM.get(kind))


def test_drop_on_model_without_model(workdir, capfd):
    out = workdir / "out"
    _checked_run(["droplets", "drop-on-model", "--out", str(out)], capfd, workdir, out, ["--model"])


def test_latin1_obj_is_no_error(workdir):
    """Not bad input: an OBJ with a Latin-1 comment (exporters write them) loads
    like its UTF-8 twin, in the mold loader and in hydrographics' raw reader."""
    from fabsim.sim.hydrographics import placement
    from fabsim.sim import model_io

    utf8 = cube_obj(workdir / "utf8.obj")
    latin1 = workdir / "latin1.obj"
    latin1.write_bytes(b"# mod\xe8le en caf\xe9\n" + utf8.read_bytes())
    a, b = model_io.load_mold(utf8), model_io.load_mold(latin1)
    assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.faces, b.faces)
    raw = placement.raw_scaled_vertices(str(latin1), "mm", 1.0)
    assert raw.shape == (8, 3)


def test_diverging_solver_says_so_and_writes_nothing(tmp_path, monkeypatch, capfd):
    """Not bad input but the same rule: a run whose sheet blows out of the forming
    chamber (free inflation at 1 MPa on a sheet yielding at 10 Pa) stops with one
    line saying where, exit 2, and leaves no DIR and no temporary sibling."""
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "out"
    before = listing(tmp_path)
    rc, err = run_cli(["thermoform", "--no-mold", "--sheet-shape", "circle", "--pressure", "1e6",
                       "--yield-stress", "10", "--hardening", "0", "--max-area", "50", "--pressure-steps", "2",
                       "--hold-steps", "2", "--out", str(out), "--quiet"], capfd)
    line = check_one_error_line(rc, err, ["unstable", "left the forming chamber"])
    assert "step" in line
    assert listing(tmp_path) == before


# --------------------------------------------------------------------------- the output folder

OUT_COMMANDS = {
    "thermoform": lambda d, o: _argv("thermoform", cube_obj(d / "cube.obj"), o, d),
    "hydrograph": lambda d, o: _argv("hydrograph", cube_obj(d / "cube.obj"), o, d),
    "droplets": lambda d, o: ["droplets", "sessile", "--frames", "1", "--out", str(o)],
    "fit-material": lambda d, o: _argv("fit-material", cube_obj(d / "cube.obj"), o, d),
    "bench": lambda d, o: ["bench", "--quick", "--pipeline", "droplets", "--out", str(o)],
    "calibrate": lambda d, o: ["device", "calibrate", str(d / "scan.xyz"), "--model", str(cube_obj(d / "cube.obj")),
                               "--out", str(o)],
}


@pytest.mark.parametrize("where", ["file", "under-a-file", "unwritable"])
@pytest.mark.parametrize("command", sorted(OUT_COMMANDS))
def test_bad_out_dir(command, where, workdir, capfd):
    """--out that cannot become a folder is bad input found up front: a file of
    that name (left as it was, not replaced), a file where a parent must go, a
    place nothing can be written (/proc)."""
    (workdir / "scan.xyz").write_text("0 0 0\n")
    blocker = workdir / "results"
    blocker.write_text("an earlier file\n")
    if where == "file":
        out = blocker
    elif where == "under-a-file":
        out = blocker / "run"
    else:
        if not Path("/proc").is_dir():
            pytest.skip("no /proc to stand for a folder nothing can be written in")
        out = Path("/proc") / "fabsim-out"
    argv = OUT_COMMANDS[command](workdir, out)
    _checked_run(argv, capfd, workdir, out, [str(out)])
    assert blocker.read_text() == "an earlier file\n"


def test_results_folder_has_the_usual_permissions(tmp_path):
    """The renamed-in temporary folder gets the umask's permissions, not mkdtemp's 0700."""
    from fabsim.sim.outputs import atomic_output_dir

    mask = os.umask(0o022)
    os.umask(mask)
    with atomic_output_dir(tmp_path / "res") as tmp:
        (tmp / "a.txt").write_text("x")
    assert (tmp_path / "res" / "a.txt").read_text() == "x"
    assert (tmp_path / "res").stat().st_mode & 0o777 == 0o777 & ~mask
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res"]


NAN_SIDE_FILES = {
    "--vents": '{"units": "mm", "vents": [{"position_mm": [NaN, 0, 20]}]}',
    "--pose-file": '{"matrix": [[1,0,0,0],[0,1,0,0],[0,0,1,NaN],[0,0,0,1]]}',
    "--directions": '[[NaN, 0, -1], [1, 0, -1]]',
}


@pytest.mark.parametrize("command,opt", [("thermoform", "--vents"), ("hydrograph", "--pose-file"),
                                         ("hydrograph-directions", "--directions")])
def test_side_file_with_nan(command, opt, workdir, capfd):
    """JSON has no NaN, but Python's reader takes one: it must not pass for a number."""
    bad = workdir / "with_nan.json"
    bad.write_text(NAN_SIDE_FILES[opt])
    out = workdir / "out"
    argv = _with_option(_argv(command, cube_obj(workdir / "cube.obj"), out, workdir), opt, str(bad))
    _checked_run(argv, capfd, workdir, out, [bad.name], "finite")


def test_measurement_with_nan(workdir, capfd):
    bad = workdir / "with_nan.csv"
    bad.write_text("pressure_pa,apex_height_mm\n50,NaN\n100,9\n")
    out = workdir / "out"
    argv = ["fit-material", str(bad), "--out", str(out), "--grid", "1", "--refine", "0", "--workers", "1"]
    _checked_run(argv, capfd, workdir, out, [bad.name], "finite")


@pytest.mark.parametrize("kind", ["missing", "text", "garbage", "empty", "directory"])
def test_device_dip_bad_report(kind, workdir, capfd):
    bad = _side_files(workdir)[kind]
    _checked_run(["device", "dip", "--emulate", "--from-report", str(bad)], capfd, workdir, workdir / "out",
                 [bad.name])


@pytest.mark.parametrize("kind", ["missing", "text", "garbage", "empty", "directory"])
def test_device_calibrate_bad_markers(kind, workdir, capfd):
    bad = _side_files(workdir)[kind]
    scan = workdir / "scan.xyz"
    scan.write_text("".join(f"{x} {y} 0\n" for x in range(30) for y in range(30)))
    out = workdir / "out"
    argv = ["device", "calibrate", str(scan), "--model", str(cube_obj(workdir / "cube.obj")), "--markers", str(bad),
            "--out", str(out)]
    _checked_run(argv, capfd, workdir, out, [bad.name])


def _painted(d: Path, mtllib: str, mtl_files: dict) -> Path:
    for name, text in mtl_files.items():
        (d / name).write_text(text)
    return _obj(d / "variant.obj", _cube_v(20.0), _CUBE_F, header=f"mtllib {mtllib}\nusemtl paint", uv=True)


@pytest.mark.parametrize("case,words", [
    ("options", "options"), ("backslash", "separators"), ("two-libraries", "merge them"),
])
def test_mtl_variants_trimesh_would_drop(case, words, workdir):
    """Materials the reader would silently drop (the pattern printed blank) are errors."""
    from fabsim.sim.errors import InputError
    from fabsim.sim.model_io import load_mold

    good_texture(workdir)
    files = {"options": ("m.mtl", {"m.mtl": "newmtl paint\nmap_Kd -s 2 2 1 tex.png\n"}),
             "backslash": ("m.mtl", {"m.mtl": "newmtl paint\nmap_Kd maps\\tex.png\n"}),
             "two-libraries": ("a.mtl b.mtl", {"a.mtl": "newmtl paint\nmap_Kd tex.png\n", "b.mtl": "newmtl x\n"})}
    lib, mtls = files[case]
    with pytest.raises(InputError, match=words):
        load_mold(_painted(workdir, lib, mtls))


@pytest.mark.parametrize("line", ["map_Kd tex.png", "map_Kd /elsewhere/on/disk/tex.png", "map_Kd my tex.png"])
def test_mtl_variants_that_load(line, workdir):
    """A texture the reader finds (also by its file name next to the .mtl, as trimesh
    looks for it, or with spaces in its name) is the colour source, no error."""
    from fabsim.sim.model_io import load_mold

    tex = good_texture(workdir)
    tex.rename(workdir / line.split(None, 1)[1].split("/")[-1])
    m = load_mold(_painted(workdir, "m.mtl", {"m.mtl": f"newmtl paint\n{line}\n"}))
    assert m.colour_source == "uv-texture"


def test_mtl_in_a_subfolder_naming_its_texture_from_there(workdir):
    """The reader looks for an .mtl's textures from the OBJ's folder, not the .mtl's:
    a texture beside an .mtl in a subfolder was dropped without a word (the pattern
    printed blank); it is an error saying where the reader looks."""
    from fabsim.sim.errors import InputError
    from fabsim.sim.model_io import load_mold

    (workdir / "materials").mkdir()
    good_texture(workdir).rename(workdir / "materials" / "tex.png")
    model = _painted(workdir, "materials/m.mtl", {"materials/m.mtl": "newmtl paint\nmap_Kd tex.png\n"})
    with pytest.raises(InputError, match="from the folder of variant.obj") as e:
        load_mold(model)
    assert e.value.path == str(workdir / "tex.png") and "not found" in e.value.problem


@pytest.mark.parametrize("where,line", [
    ("tex.png", "map_Kd tex.png"), ("tex.png", "map_Kd maps/tex.png"), ("tex.png", "map_Kd /elsewhere/tex.png"),
    ("maps/tex.png", "map_Kd maps/tex.png"), ("maps/tex.png", "map_Kd tex.png"), ("../tex.png", "map_Kd ../tex.png"),
    ("maps/tex.png", "map_Kd /maps/tex.png"),
])
def test_reader_path_is_what_the_reader_reads(where, line, workdir):
    """sim/model_io.reader_path (the checks and the GUI's project assets use it)
    finds a texture exactly when trimesh's reader loads it."""
    import trimesh

    from fabsim.sim.model_io import reader_path

    model_dir = workdir / "model"
    (model_dir / "maps").mkdir(parents=True)
    good_texture(workdir).rename(model_dir / where)
    model = _painted(model_dir, "m.mtl", {"m.mtl": f"newmtl paint\n{line}\n"})
    loaded = trimesh.load(str(model), force="mesh", process=False)
    read = getattr(loaded.visual.material, "image", None) is not None
    found = reader_path(model, line.split(None, 1)[1])
    assert (found is not None) == read, (found, read)
    if found is not None:
        assert found.resolve() == (model_dir / where).resolve()
