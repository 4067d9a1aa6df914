"""Hostile .fabsim project files (issue 19: findings 2, 5, 6 and 7 for projects).

A project may come from anyone. Opening one must never reach outside it (absolute
paths, '../', links), never unpack without limits (a small file that inflates), never
end in a traceback (a manifest that is a list, bad UTF-8, deep nesting, corrupt or
encrypted members, settings of the wrong kind or out of range, unknown versions),
and never leave its temporary folder behind. Saving follows a link to its target,
keeps the file's mode and is atomic.

Every case runs through the public API (Project.open / Project.save); a sample also
through `fabsim gui --screenshot FILE PROJECT` (the command line's way to open a
project), which must exit 2 with one `fabsim gui: error:` line. Temporary folders are
made in a private TMPDIR, so a leftover is seen even while other tests run.
"""
from __future__ import annotations

import json
import os
import stat
import struct
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import pytest

from fabsim.app.workbench import project_file
from fabsim.app.workbench.project import Placement, Project, ProjectError
from fabsim.sim.errors import FabsimError
from tests.app.cli.test_bad_input_matrix import check_one_error_line, cube_obj, listing

SECRET = "secret.txt"


@pytest.fixture
def tmp(tmp_path, monkeypatch):
    """The private temporary folder the project is unpacked in (checked empty after each case)."""
    d = tmp_path / "tmp"
    d.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(d))
    return d


@pytest.fixture
def good(tmp_path, tmp) -> Path:
    """A real project (a 20 mm cube) saved by Project.save, and a secret file beside it."""
    (tmp_path / SECRET).write_text("the user's private key\n")
    model = cube_obj(tmp_path / "cube.obj")
    p = Project()
    p.load_model(str(model), None, Placement())
    out = p.save(tmp_path / "good.fabsim")
    p.cleanup()
    return out


def manifest_of(project: Path) -> dict:
    with zipfile.ZipFile(project) as z:
        return json.loads(z.read("manifest.json"))


def rewrite(src: Path, dest: Path, change=None, manifest_bytes: bytes | None = None, extra=()) -> Path:
    """`src` copied to `dest` with its manifest changed (change(m) edits it in place, or
    manifest_bytes replaces it) and `extra` members (ZipInfo or name, bytes) added."""
    with zipfile.ZipFile(src) as z, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as out:
        for n in z.namelist():
            if n != "manifest.json":
                out.writestr(n, z.read(n))
        if manifest_bytes is None:
            m = json.loads(z.read("manifest.json"))
            if change is not None:
                change(m)
            manifest_bytes = json.dumps(m).encode()
        out.writestr("manifest.json", manifest_bytes)
        for info, data in extra:
            out.writestr(info, data)
    return dest


def patch_central(path: Path, member: str, **fields) -> Path:
    """Overwrite fields of `member`'s entry in the zip's central directory (and its local
    header where the field is there too): what a crafted file can say about itself."""
    data = bytearray(path.read_bytes())
    offsets = {"flags": (8, 6, "<H"), "method": (10, 8, "<H"), "file_size": (24, 22, "<I"),
               "external_attr": (38, None, "<I")}
    i = data.find(b"PK\x01\x02")
    while i >= 0:
        name_len = struct.unpack_from("<H", data, i + 28)[0]
        if data[i + 46:i + 46 + name_len].decode() == member:
            local = struct.unpack_from("<I", data, i + 42)[0]
            for key, value in fields.items():
                cd_off, local_off, fmt = offsets[key]
                struct.pack_into(fmt, data, i + cd_off, value)
                if local_off is not None:
                    struct.pack_into(fmt, data, local + local_off, value)
            path.write_bytes(bytes(data))
            return path
        i = data.find(b"PK\x01\x02", i + 4)
    raise AssertionError(f"{member} not in {path}")


def outside_listing(tmp_path: Path) -> set:
    return {p for p in listing(tmp_path) if not p.startswith("tmp")}


def open_fails(tmp_path: Path, tmp: Path, bad: Path, words: str) -> str:
    """Project.open(bad) gives one ProjectError line with `words`, changes nothing and
    leaves no temporary folder; an open project stays as it was. The line."""
    before = outside_listing(tmp_path)
    secret = (tmp_path / SECRET).read_bytes() if (tmp_path / SECRET).exists() else None
    p = Project()
    with pytest.raises(ProjectError) as e:
        p.open(bad)
    line = e.value.one_line()
    assert str(e.value) == line and "Traceback" not in line, str(e.value)
    assert line.startswith(str(bad)) and words in line, line
    assert p.path is None and p.model_path is None
    assert list(tmp.iterdir()) == [], f"left behind: {sorted(os.listdir(tmp))}"
    assert outside_listing(tmp_path) == before
    if secret is not None:
        assert (tmp_path / SECRET).read_bytes() == secret
    return line


# ------------------------------------------------------------------ finding 2: paths reach outside

def _set(section: str, key: str, value):
    def change(m):
        if m.get(section) is None:
            m[section] = {"folder": "assets/results", "files": []}
        m[section][key] = value
    return change


ESCAPES = [  # (case, manifest section, key)
    ("model-file", "model", "file"), ("model-texture", "model", "texture"),
    ("results-folder", "results", "folder"), ("results-vents-file", "results", "vents_file"),
    ("hydro-results-folder", "hydrographics_results", "folder"), ("pose-file", "hydrographics", "pose_file"),
    ("multi-folder", "multi_immersion", "folder"), ("choice-folder", "direction_choice", "folder"),
    ("vents-path", "thermoform", "vents_path"), ("icc-path", "thermoform", "icc_path"),
]


@pytest.mark.parametrize("how", ["absolute", "dotdot", "backslash"])
@pytest.mark.parametrize("case,section,key", ESCAPES, ids=[c[0] for c in ESCAPES])
def test_a_manifest_path_outside_the_project_is_refused(case, section, key, how, good, tmp_path, tmp):
    target = {"absolute": str(tmp_path / SECRET), "dotdot": "../../../../../../../../" + str(tmp_path / SECRET),
              "backslash": "assets\\..\\..\\" + SECRET}[how]
    bad = rewrite(good, tmp_path / "bad.fabsim", _set(section, key, target))
    line = open_fails(tmp_path, tmp, bad, f"{section}.{key}")
    assert "is not a path inside the project" in line
    # finding 7: the same words whether or not the file outside is there
    (tmp_path / SECRET).unlink()
    assert open_fails(tmp_path, tmp, bad, f"{section}.{key}") == line


def test_a_settings_file_travels_as_a_copy_inside_the_project(good, tmp_path, tmp):
    # the vents JSON set in All inputs is saved into the project and read from there on
    # opening, so the manifest never names a file on the disk it came from
    vents = tmp_path / "my_vents.json"
    vents.write_text(json.dumps({"vents": [{"position_mm": [0.0, 0.0, 5.0]}]}))
    p = Project()
    p.open(good)
    p.set_setting("vents_path", str(vents))
    saved = p.save(tmp_path / "with_vents.fabsim")
    p.cleanup()
    assert manifest_of(saved)["thermoform"]["vents_path"] == "assets/inputs/vents_path/my_vents.json"
    vents.unlink()   # the original is gone: the project still has its copy
    q = Project()
    q.open(saved)
    copy = Path(q.setting("vents_path"))
    assert copy.is_relative_to(tmp) and json.loads(copy.read_text())["vents"][0]["position_mm"] == [0.0, 0.0, 5.0]
    q.cleanup()


def test_a_settings_file_missing_from_the_project_is_refused(good, tmp_path, tmp):
    bad = rewrite(good, tmp_path / "bad.fabsim", _set("thermoform", "vents_path", "assets/inputs/vents_path/v.json"))
    assert "is not a file in the project" in open_fails(tmp_path, tmp, bad, "thermoform.vents_path")


def test_a_link_in_the_zip_is_refused(good, tmp_path, tmp):
    link = zipfile.ZipInfo("assets/model/cube.obj")
    link.external_attr = (stat.S_IFLNK | 0o777) << 16
    bad = tmp_path / "bad.fabsim"
    with zipfile.ZipFile(good) as z, zipfile.ZipFile(bad, "w") as out:
        for n in z.namelist():
            if n != "assets/model/cube.obj":
                out.writestr(n, z.read(n))
        out.writestr(link, str(tmp_path / SECRET))
    open_fails(tmp_path, tmp, bad, "is a link")


@pytest.mark.parametrize("name", ["../evil.txt", "/abs/evil.txt", "assets/../../evil.txt", "C:/evil.txt",
                                  "assets\\..\\evil.txt"])
def test_a_member_name_outside_the_project_is_refused(name, good, tmp_path, tmp):
    bad = rewrite(good, tmp_path / "bad.fabsim", extra=[(name, b"x")])
    open_fails(tmp_path, tmp, bad, "is not a plain relative name")


@pytest.mark.filterwarnings("ignore:Duplicate name")
def test_a_member_twice_is_refused(good, tmp_path, tmp):
    bad = rewrite(good, tmp_path / "bad.fabsim", extra=[("assets/model/cube.obj", b"v 0 0 0\n")])
    open_fails(tmp_path, tmp, bad, "is in the project twice")


def test_a_model_naming_a_file_outside_says_the_same_whether_it_exists(good, tmp_path, tmp):
    """An OBJ inside the project whose mtllib points outside: the mesh reader's line names
    where it looks, never whether the file outside is there."""
    obj = f"mtllib {'../' * 12}{tmp_path / 'outside.mtl'}\n" + cube_obj(tmp_path / "with_mtl.obj").read_text()
    (tmp_path / "with_mtl.obj").unlink()
    bad = tmp_path / "bad.fabsim"
    with zipfile.ZipFile(good) as z, zipfile.ZipFile(bad, "w") as out:
        for n in z.namelist():
            out.writestr(n, obj.encode() if n == "assets/model/cube.obj" else z.read(n))
    lines = []
    for present in (True, False):
        if present:
            (tmp_path / "outside.mtl").write_text("newmtl m\nKd 1 0 0\n")
        else:
            (tmp_path / "outside.mtl").unlink()
        p = Project()
        with pytest.raises(Exception) as e:
            p.open(bad)
        assert hasattr(e.value, "one_line"), repr(e.value)
        lines.append(e.value.one_line().replace(str(tmp), "TMP"))
        assert list(tmp.iterdir()) == []
    assert "not found" in lines[0] and lines[0].split("fabsim-")[0] == lines[1].split("fabsim-")[0], lines
    tail = [ln.split(": ", 1)[1] for ln in lines]
    assert tail[0] == tail[1], lines


# ------------------------------------------------------------------ finding 5: runaways

def test_a_member_declaring_3_gib_is_refused_before_unpacking(good, tmp_path, tmp):
    bad = rewrite(good, tmp_path / "bad.fabsim", extra=[("assets/results/big.bin", b"\0" * 1000)])
    patch_central(bad, "assets/results/big.bin", file_size=3 << 30)
    open_fails(tmp_path, tmp, bad, "more than a project holds")


def test_a_member_inflating_past_the_limit_is_refused(good, tmp_path, tmp, monkeypatch):
    monkeypatch.setattr(project_file, "MAX_MEMBER_BYTES", 1 << 20)
    bad = rewrite(good, tmp_path / "bad.fabsim", extra=[("assets/results/zeros.bin", b"\0" * (2 << 20))])
    assert bad.stat().st_size < 100_000
    open_fails(tmp_path, tmp, bad, "unpacks to 2 MiB, more than a project holds (limit 1 MiB)")


def test_members_inflating_past_the_total_are_refused(good, tmp_path, tmp, monkeypatch):
    monkeypatch.setattr(project_file, "MAX_TOTAL_BYTES", 3 << 20)
    extra = [(f"assets/results/zeros{i}.bin", b"\0" * (1 << 20)) for i in range(4)]
    open_fails(tmp_path, tmp, rewrite(good, tmp_path / "bad.fabsim", extra=extra), "more than a project holds")


def test_a_directory_that_lies_about_a_size_stops_the_unpacking(good, tmp_path, tmp):
    """The directory says 100 bytes, the member holds 4 MiB: unpacking stops at what it said."""
    bad = rewrite(good, tmp_path / "bad.fabsim", extra=[("assets/results/liar.bin", os.urandom(4 << 20))])
    patch_central(bad, "assets/results/liar.bin", file_size=100)
    open_fails(tmp_path, tmp, bad, "liar.bin")


def test_too_many_members_are_refused(good, tmp_path, tmp, monkeypatch):
    monkeypatch.setattr(project_file, "MAX_MEMBERS", 50)
    extra = [(f"assets/results/f{i}.txt", b"x") for i in range(60)]
    open_fails(tmp_path, tmp, rewrite(good, tmp_path / "bad.fabsim", extra=extra), "more than a project holds")


def test_an_end_record_declaring_a_million_members_is_refused(good, tmp_path, tmp):
    data = bytearray(good.read_bytes())
    i = data.rfind(b"PK\x05\x06")
    struct.pack_into("<I", data, i + 12, 1 << 30)   # a 1 GiB central directory
    bad = tmp_path / "bad.fabsim"
    bad.write_bytes(bytes(data))
    open_fails(tmp_path, tmp, bad, "zip directory")


def test_a_manifest_inflating_past_its_limit_is_refused(good, tmp_path, tmp):
    m = manifest_of(good)
    text = json.dumps(m)[:-1] + ", " + " " * (17 << 20) + "}"
    bad = rewrite(good, tmp_path / "bad.fabsim", manifest_bytes=text.encode())
    assert bad.stat().st_size < 1 << 20
    open_fails(tmp_path, tmp, bad, "manifest.json")


def test_a_fifo_is_not_read(tmp_path, tmp):
    fifo = tmp_path / "pipe.fabsim"
    os.mkfifo(fifo)
    open_fails(tmp_path, tmp, fifo, "not a file")


# ------------------------------------------------------------------ finding 6: one line, no traceback

MANIFESTS = [  # (case, manifest bytes, words)
    ("list", b"[1, 2, 3]", "not a table of keys"), ("string", b'"fabsim"', "not a table of keys"),
    ("number", b"5", "not a table of keys"), ("bad-utf8", b'{"format": "\xff\xfe"}', "not UTF-8"),
    ("deep", b"[" * 100_000 + b"]" * 100_000, "nested too deeply"), ("not-json", b"{not json", "not JSON"),
    ("empty", b"", "not JSON"), ("huge-number", b'{"version": 1' + b"1" * 5000 + b"}", "not JSON"),
]


@pytest.mark.parametrize("case,text,words", MANIFESTS, ids=[c[0] for c in MANIFESTS])
def test_a_manifest_that_is_not_a_table(case, text, words, good, tmp_path, tmp):
    open_fails(tmp_path, tmp, rewrite(good, tmp_path / "bad.fabsim", manifest_bytes=text), words)


def _corrupt_deflate(good: Path, bad: Path, member: str) -> Path:
    data = bytearray(rewrite(good, bad).read_bytes())
    with zipfile.ZipFile(bad) as z:
        info = z.getinfo(member)
    start = info.header_offset + 30 + len(info.filename.encode()) + len(info.extra)
    for k in range(start, start + min(info.compress_size, 64)):
        data[k] ^= 0x5A
    bad.write_bytes(bytes(data))
    return bad


@pytest.mark.parametrize("member", ["manifest.json", "assets/model/cube.obj"])
def test_corrupt_deflate(member, good, tmp_path, tmp):
    open_fails(tmp_path, tmp, _corrupt_deflate(good, tmp_path / "bad.fabsim", member), "corrupt")


@pytest.mark.parametrize("member", ["manifest.json", "assets/model/cube.obj"])
def test_unknown_compression_method(member, good, tmp_path, tmp):
    bad = patch_central(rewrite(good, tmp_path / "bad.fabsim"), member, method=99)
    open_fails(tmp_path, tmp, bad, "compression method 99")


@pytest.mark.parametrize("member", ["manifest.json", "assets/model/cube.obj"])
def test_encryption_flag(member, good, tmp_path, tmp):
    bad = patch_central(rewrite(good, tmp_path / "bad.fabsim"), member, flags=0x1)
    open_fails(tmp_path, tmp, bad, "encrypted")


def test_a_truncated_project(good, tmp_path, tmp):
    bad = tmp_path / "bad.fabsim"
    bad.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    open_fails(tmp_path, tmp, bad, "not a fabsim project")


@pytest.mark.parametrize("version,words", [(-5, "version -5"), (0, "version 0"), (2, "newer fabsim"),
                                           (10**30, "newer fabsim"), ("one", "version 'one'"),
                                           (True, "version True"), (1.0, "version 1.0"), (None, "version None")])
def test_a_version_this_fabsim_does_not_read(version, words, good, tmp_path, tmp):
    bad = rewrite(good, tmp_path / "bad.fabsim", lambda m: m.__setitem__("version", version))
    open_fails(tmp_path, tmp, bad, words)


SETTINGS = [  # (case, change, words): each checked against the field's declaration (sim/options.py)
    ("pressure-text", lambda m: m.__setitem__("thermoform", {"pressure_pa": "x"}), "thermoform.pressure_pa"),
    ("pressure-negative", lambda m: m.__setitem__("thermoform", {"pressure_pa": -1}), "out of range"),
    ("dpi-range", lambda m: m.__setitem__("thermoform", {"dpi": 5000}), "thermoform.dpi: 5000 is out of range"),
    ("dpi-float", lambda m: m.__setitem__("thermoform", {"dpi": 300.5}), "is not a whole number"),
    ("threads-text", lambda m: m.__setitem__("thermoform", {"threads": "all"}), "thermoform.threads"),
    ("max-area-zero", lambda m: m.__setitem__("thermoform", {"max_area_mm2": 0}), "thermoform.max_area_mm2"),
    ("max-area-nan", lambda m: m.__setitem__("thermoform", {"max_area_mm2": float("nan")}), "out of range"),
    ("solver-choice", lambda m: m.__setitem__("thermoform", {"linear_solver": "magic"}), "is not one of"),
    ("flag-number", lambda m: m.__setitem__("thermoform", {"bending": 1}), "is not true or false"),
    ("thermo-list", lambda m: m.__setitem__("thermoform", [1]), "thermoform"),
    ("hydro-dpi", lambda m: m.__setitem__("hydrographics", {"dpi": 0}), "hydrographics.dpi"),
    ("hydro-film", lambda m: m.__setitem__("hydrographics", {"film_model": "magic"}), "hydrographics.film_model"),
    ("hydro-pose", lambda m: m.__setitem__("hydrographics", {"pose": [1, 2, "x", 4, 5, 6]}), "hydrographics.pose"),
    ("hydro-unknown", lambda m: m.__setitem__("hydrographics", {"colour": 1}), "hydrographics.colour"),
    ("units", lambda m: m["model"].__setitem__("units", "furlong"), "model.units"),
    ("scale-negative", lambda m: m["model"].__setitem__("scale", -2), "model.scale"),
    ("rotate-short", lambda m: m["model"].__setitem__("rotate_deg", [1, 2]), "model.rotate_deg"),
    ("model-list", lambda m: m.__setitem__("model", [1]), "model"),
    ("model-file-number", lambda m: m["model"].__setitem__("file", 5), "model.file"),
    ("vents-text", lambda m: m.__setitem__("vents", "many"), "vents"),
    ("vent-inf", lambda m: m.__setitem__("vents", [{"position_mm": [1, 2, float("inf")]}]), "vents"),
    ("directions-table", lambda m: m.__setitem__("directions", {"a": 1}), "directions"),
    ("patterns-huge", lambda m: m.__setitem__("multi_immersion", {"folder": "assets/model", "patterns": [1e308]}),
     "multi_immersion.patterns"),
    ("multi-film", lambda m: m.__setitem__("multi_immersion", {"folder": "assets/model", "film_model": 3}),
     "multi_immersion.film_model"),
    ("summary-number", lambda m: m.__setitem__("direction_choice", {"folder": "assets/model", "summary": 3}),
     "direction_choice.summary"),
    ("files-table", lambda m: m.__setitem__("results", {"folder": "assets/model", "files": {"a": 1}}),
     "results.files"),
    ("name-number", lambda m: m.__setitem__("name", 5), "name"),
    ("long-value", lambda m: m.__setitem__("thermoform", {"units": "u" * 100_000}), "thermoform.units"),
]


@pytest.mark.parametrize("case,change,words", SETTINGS, ids=[c[0] for c in SETTINGS])
def test_a_setting_of_the_wrong_kind_or_range(case, change, words, good, tmp_path, tmp):
    line = open_fails(tmp_path, tmp, rewrite(good, tmp_path / "bad.fabsim", change), words)
    assert len(line) < 400, line


@pytest.mark.parametrize("report", [b"[1, 2]", b"[" * 100_000, b'{"ok": "\xff"}', b"{not json"])
def test_a_broken_report_of_a_saved_run_opens_without_it(report, good, tmp_path, tmp):
    def change(m):
        m["results"] = {"folder": "assets/results", "files": ["report.json"]}
    bad = rewrite(good, tmp_path / "bad.fabsim", change, extra=[("assets/results/report.json", report)])
    p = Project()
    p.open(bad)
    assert p.results_dir is not None and p.report is None
    p.cleanup()
    assert list(tmp.iterdir()) == []


@pytest.mark.parametrize("header", ["{'descr': '<i8', 'fortran_order': False, 'shape': (1000000000000,), }",
                                    "{'descr': '<f8', 'fortran_order': False, 'shape': (3,), }",
                                    "{'descr': '|O', 'fortran_order': False, 'shape': (3,), }", "garbage"])
def test_a_broken_face_region_is_no_region(header, good, tmp_path, tmp):
    """A face_region.npy claiming 10^12 faces, of floats, of objects, or no .npy at all: no regions,
    nothing allocated, no traceback."""
    h = header.encode().ljust(118) + b"\n"
    npy = b"\x93NUMPY\x01\x00" + struct.pack("<H", len(h)) + h + b"\0" * 24

    def change(m):
        m["directions"] = [[0, 0, 1]]
        m["multi_immersion"] = {"folder": "assets/multi_immersion", "files": ["face_region.npy"],
                                "directions": [[0, 0, 1]], "film_model": "stokes", "patterns": [],
                                "face_region": "face_region.npy"}
    bad = rewrite(good, tmp_path / "bad.fabsim", change, extra=[("assets/multi_immersion/face_region.npy", npy)])
    p = Project()
    p.open(bad)
    assert p.multi is not None and p.multi.face_region() is None
    p.cleanup()


def test_the_good_project_opens_and_leaves_nothing_when_closed(good, tmp_path, tmp):
    p = Project()
    p.open(good)
    assert p.mold is not None and Path(p.model_path).is_relative_to(tmp)
    p.cleanup()
    assert list(tmp.iterdir()) == []


# ------------------------------------------------------------------ finding 7: saving

def test_saving_over_a_link_writes_its_target(good, tmp_path, tmp):
    real = tmp_path / "synced" / "real.fabsim"
    real.parent.mkdir()
    real.write_bytes(good.read_bytes())
    link = tmp_path / "link.fabsim"
    link.symlink_to(real)
    p = Project()
    p.open(link)
    p.set_setting("max_area_mm2", 7.0)
    p.save(link)
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert manifest_of(real)["thermoform"] == {"max_area_mm2": 7.0}
    assert sorted(os.listdir(real.parent)) == ["real.fabsim"]   # no temporary file left
    p.cleanup()


def test_saving_keeps_the_mode_and_a_new_file_gets_the_umask(good, tmp_path, tmp):
    os.chmod(good, 0o640)
    p = Project()
    p.open(good)
    p.save(good)
    assert stat.S_IMODE(good.stat().st_mode) == 0o640
    old = os.umask(0o027)
    try:
        new = p.save(tmp_path / "new.fabsim")
    finally:
        os.umask(old)
    assert stat.S_IMODE(new.stat().st_mode) == 0o640   # 0o666 & ~0o027
    p.cleanup()


def test_a_failed_save_keeps_the_old_file_and_leaves_no_temporary_file(good, tmp_path, tmp, monkeypatch):
    p = Project()
    p.open(good)
    p.set_setting("max_area_mm2", 7.0)
    before = good.read_bytes()
    Path(p.model_path).unlink()   # the model vanished: the save fails half-way
    with pytest.raises((OSError, FabsimError)):
        p.save(good)
    assert good.read_bytes() == before
    assert sorted(f.name for f in tmp_path.iterdir() if f.name.startswith(".")) == []
    p.cleanup()


def test_a_save_the_reader_would_refuse_is_not_written(good, tmp_path, tmp, monkeypatch):
    p = Project()
    p.open(good)
    monkeypatch.setattr(project_file, "MAX_MEMBER_BYTES", 100)
    before = good.read_bytes()
    with pytest.raises(ProjectError, match="more than a project holds"):
        p.save(good)
    assert good.read_bytes() == before
    assert sorted(f.name for f in tmp_path.iterdir() if f.name.startswith(".")) == []
    p.cleanup()


# ------------------------------------------------------------------ the GUI's entry: `fabsim gui PROJECT`

def _gui_cases(good: Path, tmp_path: Path) -> dict:
    big = rewrite(good, tmp_path / "big.fabsim", extra=[("assets/results/big.bin", b"\0" * 1000)])
    patch_central(big, "assets/results/big.bin", file_size=3 << 30)
    return {
        "escape": (rewrite(good, tmp_path / "escape.fabsim", _set("model", "file", str(tmp_path / SECRET))),
                   "model.file"),
        "bomb": (big, "more than a project holds"),
        "list": (rewrite(good, tmp_path / "list.fabsim", manifest_bytes=b"[]"), "not a table of keys"),
        "version": (rewrite(good, tmp_path / "version.fabsim", lambda m: m.__setitem__("version", -5)),
                    "version -5"),
        "pressure": (rewrite(good, tmp_path / "pressure.fabsim",
                             lambda m: m.__setitem__("thermoform", {"pressure_pa": "x"})), "thermoform.pressure_pa"),
    }


@pytest.mark.parametrize("case", ["escape", "bomb", "list", "version", "pressure"])
def test_the_gui_opening_a_hostile_project_says_one_line(case, good, tmp_path, tmp):
    pytest.importorskip("PySide6", reason="PySide6 is not installed (pip install -e '.[gui]')")
    from fabsim.app.gui.xvfb import xvfb_available

    if not (os.environ.get("DISPLAY") or xvfb_available()):
        pytest.skip("no X display and no Xvfb for `fabsim gui --screenshot`")
    bad, words = _gui_cases(good, tmp_path)[case]
    before = outside_listing(tmp_path)
    # on X (its own Xvfb), as a user runs it: Qt's offscreen platform adds a line of its own
    env = dict(os.environ, FABSIM_GUI_STATE_DIR=str(tmp_path / "tmp-state"), FABSIM_GUI_NO_CONFIRM="1",
               TMPDIR=str(tmp))
    env.pop("QT_QPA_PLATFORM", None)
    r = subprocess.run([str(Path(sys.executable).parent / "fabsim"), "gui", "--screenshot", str(tmp_path / "shot.png"), str(bad)],
                       cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    line = check_one_error_line(r.returncode, r.stderr, [bad.name])
    assert words in line, line
    assert outside_listing(tmp_path) == before, sorted(outside_listing(tmp_path) - before)
    assert [f.name for f in tmp.iterdir() if f.name.startswith("fabsim-")] == []
