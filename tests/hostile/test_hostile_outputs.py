"""Hostile output folders and file options (issue 19, findings 1, 3 and the file
options of 5 and 6), through the real command line in a subprocess.

Each refused case: exit code 2, ONE line on stderr naming the folder or the
option, no traceback, every file outside --out byte for byte as it was, and no
temporary folder (`.tmp-`, `.old-`, `.fabsim-tmp-`) left anywhere. Each legal
case: the run succeeds and every file fabsim did not write survives byte for byte.

Disk full and mount points run the command inside a private mount namespace
(`unshare -rm`) on a tiny tmpfs: a real ENOSPC from a real filesystem, a real
mount point. Without unshare they are skipped; the size limit of a process
(RLIMIT_FSIZE, EFBIG) stands in for a full disk then, and always runs.
"""
from __future__ import annotations

import hashlib
import json
import os
import resource
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from fabsim.sim.files import SETTINGS_FILE_LIMIT, TABLE_FILE_LIMIT
from fabsim.sim.outputs import RESULT_MANIFEST
from tests.app.cli.test_bad_input_matrix import check_one_error_line, cube_obj, grid_node_csv

TIMEOUT_S = 120
TEMP_MARKS = (".tmp-", ".old-", ".fabsim-tmp-", "fabsim-write-check", ".partial")
# the quickest complete run: one frame of a sessile drop (about a second)
QUICK_RUN = ["droplets", "sessile", "--frames", "1", "--quiet"]


def fabsim(argv, cwd: Path, env=None, preexec_fn=None, prefix=()) -> tuple[int, str]:
    cmd = [*prefix, sys.executable, "-m", "fabsim", *argv]
    e = {**os.environ, "OMP_NUM_THREADS": "1", **(env or {})}
    proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=TIMEOUT_S, env=e,
                          preexec_fn=preexec_fn)
    return proc.returncode, proc.stderr


def snapshot(root: Path) -> dict:
    """{relative path: what it is and, for files, a hash of the bytes}, links not followed."""
    out = {}
    for p in sorted(root.rglob("*")):
        rel = str(p.relative_to(root))
        if p.is_symlink():
            out[rel] = ("link", os.readlink(p))
        elif p.is_dir():
            out[rel] = ("dir",)
        elif p.is_file():
            out[rel] = ("file", hashlib.sha256(p.read_bytes()).hexdigest())
        else:
            out[rel] = ("special", p.stat().st_mode)
    return out


def no_temp_left(*roots: Path) -> None:
    for root in roots:
        left = [str(p) for p in root.rglob("*") if any(m in p.name for m in TEMP_MARKS)]
        assert not left, f"left behind: {left}"


def refused(argv, cwd: Path, watch: Path, names, problem=None, **kw) -> str:
    """Run; assert the one-line error and that nothing under `watch` changed."""
    before = snapshot(watch)
    rc, err = fabsim(argv, cwd, **kw)
    line = check_one_error_line(rc, err, names, problem)
    after = snapshot(watch)
    assert after == before, (f"changed: added {sorted(set(after) - set(before))}, removed "
                             f"{sorted(set(before) - set(after))}, modified "
                             f"{sorted(k for k in before if k in after and before[k] != after[k])}")
    no_temp_left(watch)
    return line


@pytest.fixture
def work(tmp_path):
    """A working folder holding a user's files: a mold, notes, a nested folder."""
    d = tmp_path / "work"
    d.mkdir()
    cube_obj(d / "mold.obj")
    (d / "notes.txt").write_text("my notes\n")
    (d / "sub").mkdir()
    (d / "sub" / "data.bin").write_bytes(bytes(range(256)))
    return d


# --------------------------------------------------------------------------- --out on a user's folder

def _out_commands(d: Path, out: str) -> dict:
    mold = str(d / "mold.obj")
    (d / "scan.xyz").write_text("0 0 0\n")
    return {
        "thermoform": ["thermoform", mold, "--max-area", "8", "--dpi", "10", "--no-preview", "--out", out],
        "hydrograph": ["hydrograph", mold, "--dpi", "20", "--no-preview", "--out", out],
        "multi-immersion": ["hydrograph", mold, "--dpi", "20", "--no-preview", "--directions", "0,0,-1;1,0,-1",
                            "--out", out],
        "droplets": [*QUICK_RUN, "--out", out],
        "fit-material": ["fit-material", str(grid_node_csv(d)), "--mold", mold, "--grid", "1", "--refine", "0",
                         "--workers", "1", "--out", out],
        "bench": ["bench", "--quick", "--pipeline", "droplets", "--out", out],
        "demo": ["demo", "--out", out],
        "calibrate": ["device", "calibrate", str(d / "scan.xyz"), "--model", mold, "--out", out],
    }


COMMANDS = ["bench", "calibrate", "demo", "droplets", "fit-material", "hydrograph", "multi-immersion", "thermoform"]


@pytest.mark.parametrize("command", COMMANDS)
def test_out_dot_in_a_folder_of_user_files_is_refused(command, work):
    """Finding 1: `--out .` erased the current folder, input mold included."""
    argv = _out_commands(work, ".")[command]
    refused(argv, work, work, ["."], "not an earlier fabsim result")


@pytest.mark.parametrize("command", ["thermoform", "droplets", "calibrate"])
def test_out_the_inputs_folder_and_home_are_refused(command, work, tmp_path):
    """--out = the folder holding the input, given by its full path; and a home folder."""
    refused(_out_commands(work, str(work))[command], tmp_path, tmp_path, [str(work)], "not an earlier fabsim result")
    home = tmp_path / "home"
    (home / ".ssh").mkdir(parents=True)
    (home / ".ssh" / "id_rsa").write_text("secret\n")
    (home / ".bashrc").write_text("alias ll='ls -l'\n")
    refused(_out_commands(work, str(home))[command], work, tmp_path, [str(home)], "not an earlier fabsim result")


def test_a_result_with_a_users_file_added_is_refused(work, tmp_path):
    out = tmp_path / "res"
    rc, err = fabsim([*QUICK_RUN, "--out", str(out)], work)
    assert rc == 0, err
    (out / "my_measurements.csv").write_text("x,y\n1,2\n")
    line = refused([*QUICK_RUN, "--out", str(out)], work, tmp_path, [str(out)])
    assert "my_measurements.csv" in line and "did not write" in line


def test_rerun_replaces_the_earlier_result_and_only_it(work, tmp_path):
    """A second run into its own earlier result succeeds: the earlier result's files
    the new run does not write again are gone, nothing else changed."""
    out = tmp_path / "res"
    rc, err = fabsim([*QUICK_RUN, "--save-frames", "--out", str(out)], work)
    assert rc == 0, err
    assert (out / "frames" / "00000.ply").is_file()
    inode = out.stat().st_ino
    before_work = snapshot(work)
    rc, err = fabsim([*QUICK_RUN, "--out", str(out)], work)
    assert rc == 0, err
    assert sorted(p.name for p in out.iterdir()) == [RESULT_MANIFEST, "report.json"], "stale frames/ mixed in"
    assert json.loads((out / RESULT_MANIFEST).read_text())["files"] == ["report.json"]
    assert out.stat().st_ino == inode, "the folder itself is kept, its files replaced"
    assert snapshot(work) == before_work
    no_temp_left(tmp_path)


def test_a_result_from_before_the_manifest_is_recognised(work, tmp_path):
    """A folder written before RESULT_MANIFEST existed: its report.json lists its files."""
    out = tmp_path / "res"
    out.mkdir()
    (out / "report.json").write_text(json.dumps({"pipeline": "thermoform", "files": ["pattern.png"]}))
    (out / "pattern.png").write_bytes(b"old")
    rc, err = fabsim([*QUICK_RUN, "--out", str(out)], work)
    assert rc == 0, err
    assert sorted(p.name for p in out.iterdir()) == [RESULT_MANIFEST, "report.json"]
    assert json.loads((out / "report.json").read_text())["pipeline"] != "thermoform"


def test_out_an_empty_current_folder_writes_into_it(tmp_path):
    """`--out .` in an empty folder: the results go into it; the folder (the shell's
    working folder) is not renamed away and replaced."""
    d = tmp_path / "empty"
    d.mkdir()
    inode = d.stat().st_ino
    rc, err = fabsim([*QUICK_RUN, "--out", "."], d)
    assert rc == 0, err
    assert d.stat().st_ino == inode
    assert sorted(p.name for p in d.iterdir()) == [RESULT_MANIFEST, "report.json"]
    no_temp_left(tmp_path)


def test_a_failed_run_leaves_the_earlier_result_alone(work, tmp_path):
    out = tmp_path / "res"
    rc, err = fabsim([*QUICK_RUN, "--out", str(out)], work)
    assert rc == 0, err
    (work / "nan.obj").write_text("v 0 0 0\nv 20 0 0\nv 0 20 0\nv 5 5 nan\nf 1 3 2\nf 1 2 4\nf 2 3 4\nf 3 1 4\n")
    refused(["thermoform", str(work / "nan.obj"), "--out", str(out), "--quiet"], work, tmp_path, ["nan.obj"])


# --------------------------------------------------------------------------- disk full, mount points

def _unshare_ok() -> bool:
    if shutil.which("unshare") is None:
        return False
    try:
        return subprocess.run(["unshare", "-rm", "sh", "-c", "mount -t tmpfs -o size=64k none /mnt"],
                              capture_output=True, timeout=20).returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        return False


needs_unshare = pytest.mark.skipif(not _unshare_ok(), reason="no private mount namespace (unshare -rm) here")


def _in_namespace(tmp_path: Path, size_kb: int, argv_after_mount: list[str], cwd: Path, fill: bool = False):
    """Run fabsim in a private mount namespace with a tmpfs of size_kb on tmp_path/mnt."""
    mnt = tmp_path / "mnt"
    mnt.mkdir(exist_ok=True)
    script = (f"mount -t tmpfs -o size={size_kb}k none {mnt} && "
              + (f"(head -c {size_kb * 1024} /dev/zero > {mnt}/filler 2>/dev/null || true) && " if fill else "")
              + '"$@"; rc=$?; echo ==listing== >&2; ls -laR ' + str(mnt) + ' >&2; exit $rc')
    cmd = ["unshare", "-rm", "sh", "-c", script, "sh", sys.executable, "-m", "fabsim", *argv_after_mount]
    proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=TIMEOUT_S,
                          env={**os.environ, "OMP_NUM_THREADS": "1"})
    # the listing of the tmpfs (it vanishes with the namespace) follows fabsim's stderr
    err, _, listing = proc.stderr.partition("==listing==\n")
    return proc.returncode, err, listing


@needs_unshare
def test_disk_full_is_one_line_and_leaves_nothing(work, tmp_path):
    """Finding 6: disk full gave a traceback. A 64 KiB tmpfs cannot hold the results."""
    out = tmp_path / "mnt" / "res"
    rc, err, listing = _in_namespace(tmp_path, 64, [*QUICK_RUN, "--save-frames", "--frames", "3", "--out",
                                                    str(out)], work)
    check_one_error_line(rc, err, [str(out)], "no space left on device")
    assert "res" not in listing and ".tmp-" not in listing, listing


@needs_unshare
def test_disk_full_in_an_earlier_result_keeps_it(work, tmp_path):
    """A full disk while writing into an existing (empty) folder on it: one line, no temp folder inside."""
    rc, err, listing = _in_namespace(tmp_path, 64, [*QUICK_RUN, "--save-frames", "--frames", "3", "--out",
                                                    str(tmp_path / "mnt")], work)
    check_one_error_line(rc, err, [str(tmp_path / "mnt")], "no space left on device")
    assert ".fabsim-tmp-" not in listing and RESULT_MANIFEST not in listing, listing


@needs_unshare
def test_out_on_a_mount_point_writes_into_it(work, tmp_path):
    """Finding 6: `--out` on a mount point gave a traceback (a mount point cannot be renamed)."""
    mnt = tmp_path / "mnt"
    rc, err, listing = _in_namespace(tmp_path, 16384, [*QUICK_RUN, "--out", str(mnt)], work)
    assert rc == 0, err
    assert "report.json" in listing and RESULT_MANIFEST in listing and ".fabsim-tmp-" not in listing, listing


def _file_size_limit(nbytes: int):
    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (nbytes, nbytes))
    return limit


def test_a_write_the_system_refuses_is_one_line(work, tmp_path):
    """The size limit of the process (EFBIG, the path disk full also takes): one line, nothing left."""
    out = tmp_path / "res"
    refused([*QUICK_RUN, "--save-frames", "--frames", "2", "--out", str(out)], work, tmp_path, [str(out)],
            "file too large", preexec_fn=_file_size_limit(4096))
    assert not out.exists()


# --------------------------------------------------------------------------- --log and --screenshot

DIP = ["device", "dip", "--emulate", "--time-scale", "500", "--depth", "5", "--activation", "0", "--hold", "0",
       "--quiet"]


def _special_files(d: Path) -> dict:
    fifo = d / "pipe"
    os.mkfifo(fifo)
    folder = d / "a_folder"
    folder.mkdir()
    (folder / "inside.txt").write_text("kept\n")
    sock = d / "sock"
    s = socket.socket(socket.AF_UNIX)
    s.bind(str(sock))
    s.close()
    return {"a named pipe": fifo, "a folder": folder, "a socket": sock}


@pytest.mark.parametrize("kind", ["a named pipe", "a folder", "a socket"])
def test_log_over_a_non_file_is_refused_before_the_job(kind, work, tmp_path):
    """Finding 3: --log renamed the log over whatever was at PATH (/dev/full as root);
    a folder gave a traceback after the whole job ran. Now: refused first."""
    target = _special_files(tmp_path)[kind]
    line = refused([*DIP, "--log", str(target)], work, tmp_path, ["--log"], kind)
    assert str(target) in line


def test_log_over_someone_elses_file_is_refused(work, tmp_path):
    mine = tmp_path / "thesis.tex"
    mine.write_text("\\documentclass{article}\n")
    refused([*DIP, "--log", str(mine)], work, tmp_path, ["--log"], "not a fabsim job log")


def test_log_through_a_link_replaces_its_target_atomically(work, tmp_path):
    """A job log (ours) behind a link: the run replaces the target, the link stays a link."""
    logs = tmp_path / "logs"
    logs.mkdir()
    real = logs / "dip.jsonl"
    link = tmp_path / "latest.jsonl"
    rc, err = fabsim([*DIP, "--log", str(real)], work)
    assert rc == 0, err
    first = real.read_text()
    link.symlink_to(real)
    rc, err = fabsim([*DIP, "--log", str(link)], work)
    assert rc == 0, err
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert real.read_text() != first and json.loads(real.read_text().splitlines()[0])["event"] == "job"
    assert sorted(p.name for p in logs.iterdir()) == ["dip.jsonl"]
    no_temp_left(tmp_path)


@pytest.mark.parametrize("kind", ["a named pipe", "a folder"])
def test_screenshot_over_a_non_file_is_refused(kind, work, tmp_path):
    target = _special_files(tmp_path)[kind]
    refused(["gui", "--screenshot", str(target)], work, tmp_path, ["--screenshot"], kind)


# --------------------------------------------------------------------------- files read from options

def _sparse(path: Path, size: int) -> Path:
    with open(path, "wb") as fh:
        fh.truncate(size)
    return path


def _read_cases(d: Path) -> dict:
    """name -> (argv, the file the line must name, the problem). Every other input is valid."""
    mold = str(d / "mold.obj")
    fifo = d / "fifo.json"
    if not fifo.exists():
        os.mkfifo(fifo)
    big_json = _sparse(d / "big.json", SETTINGS_FILE_LIMIT + 1)
    big_csv = _sparse(d / "big.csv", TABLE_FILE_LIMIT + 1)
    tf = ["thermoform", mold, "--max-area", "8", "--dpi", "10", "--no-preview", "--quiet"]
    hy = ["hydrograph", mold, "--dpi", "20", "--no-preview", "--quiet"]
    (d / "scan.xyz").write_text("0 0 0\n")
    cal = ["device", "calibrate", "--model", mold, "--quiet"]
    return {
        "--vents /dev/zero": ([*tf, "--vents", "/dev/zero"], "/dev/zero", "character device"),
        "--vents fifo": ([*tf, "--vents", str(fifo)], str(fifo), "named pipe"),
        "--vents folder": ([*tf, "--vents", str(d / "sub")], "sub", "folder"),
        "--vents over the limit": ([*tf, "--vents", str(big_json)], "big.json", "over the limit"),
        "--pose-file /dev/zero": ([*hy, "--pose-file", "/dev/zero"], "/dev/zero", "character device"),
        "--pose-file fifo": ([*hy, "--pose-file", str(fifo)], str(fifo), "named pipe"),
        "--directions fifo": ([*hy, "--directions", str(fifo)], str(fifo), "named pipe"),
        "--directions over the limit": ([*hy, "--directions", str(big_json)], "big.json", "over the limit"),
        "--icc /dev/zero": ([*tf, "--icc", "/dev/zero"], "/dev/zero", "character device"),
        "fit-material /dev/zero": (["fit-material", "/dev/zero", "--mold", mold, "--grid", "1", "--workers", "1"],
                                   "/dev/zero", "character device"),
        "fit-material csv over the limit": (["fit-material", str(big_csv), "--mold", mold, "--grid", "1",
                                             "--workers", "1"], "big.csv", "over the limit"),
        "--from-report /dev/zero": (["device", "dip", "--emulate", "--from-report", "/dev/zero", "--quiet"],
                                    "/dev/zero", "character device"),
        "--markers /dev/zero": ([*cal, str(d / "scan.xyz"), "--markers", "/dev/zero"], "/dev/zero",
                                "character device"),
        "calibrate scan fifo": ([*cal, str(fifo)], str(fifo), "named pipe"),
        "calibrate scan /dev/zero": (["device", "calibrate", "/dev/zero", "--model", mold], "/dev/zero",
                                     "character device"),
    }


READ_CASES = ["--vents /dev/zero", "--vents fifo", "--vents folder", "--vents over the limit",
              "--pose-file /dev/zero", "--pose-file fifo", "--directions fifo", "--directions over the limit",
              "--icc /dev/zero", "fit-material /dev/zero", "fit-material csv over the limit",
              "--from-report /dev/zero", "--markers /dev/zero", "calibrate scan fifo", "calibrate scan /dev/zero"]


@pytest.mark.parametrize("case", READ_CASES)
def test_files_read_from_options_are_bounded_regular_files(case, work, tmp_path):
    """Findings 5/6: `--vents /dev/zero` was read forever. Every file an option
    names is a regular file below a documented size, else one line, at once."""
    argv, name, problem = _read_cases(work)[case]
    out = tmp_path / "res"
    if argv[:2] != ["device", "dip"]:
        argv = [*argv, "--out", str(out)]
    refused(argv, work, tmp_path, [name], problem)
    assert not out.exists()


# --------------------------------------------------------------------------- the replacement itself

def test_an_earlier_results_folder_and_file_names_swap(tmp_path):
    """The new result has a file where the earlier one had a folder, and a folder
    where it had a file: each earlier entry goes, the new one comes, nothing else."""
    from fabsim.sim.outputs import atomic_output_dir

    out = tmp_path / "res"
    with atomic_output_dir(out) as tmp:
        (tmp / "frames").mkdir()
        (tmp / "frames" / "0.ply").write_text("old frame")
        (tmp / "pose").write_text("old pose")
        (tmp / "stale.png").write_text("old")
    with atomic_output_dir(out) as tmp:
        (tmp / "frames").write_text("now a file")
        (tmp / "pose").mkdir()
        (tmp / "pose" / "1.json").write_text("{}")
    assert snapshot(out) == {RESULT_MANIFEST: snapshot(out)[RESULT_MANIFEST],
                             "frames": ("file", hashlib.sha256(b"now a file").hexdigest()),
                             "pose": ("dir",), "pose/1.json": ("file", hashlib.sha256(b"{}").hexdigest())}
    assert json.loads((out / RESULT_MANIFEST).read_text())["files"] == ["frames", "pose/1.json"]
    no_temp_left(tmp_path)


def test_a_replacement_cut_short_leaves_a_folder_the_next_run_recognises(tmp_path, monkeypatch):
    """Killed between moving the new files in and removing the stale ones: the
    manifest then lists both runs' files, so the next run replaces them all."""
    from fabsim.sim import outputs

    out = tmp_path / "res"
    with outputs.atomic_output_dir(out) as tmp:
        (tmp / "a.txt").write_text("1")
        (tmp / "stale.txt").write_text("1")

    def cut_short(*args):
        raise KeyboardInterrupt
    monkeypatch.setattr(outputs, "_remove_old", cut_short)
    with pytest.raises(KeyboardInterrupt):
        with outputs.atomic_output_dir(out) as tmp:
            (tmp / "a.txt").write_text("2")
    monkeypatch.undo()
    outputs.check_output_dir(out)  # still recognised as fabsim's
    with outputs.atomic_output_dir(out) as tmp:
        (tmp / "b.txt").write_text("3")
    assert sorted(p.name for p in out.iterdir()) == [RESULT_MANIFEST, "b.txt"]


def test_the_pose_file_the_gui_saves_follows_a_link_and_refuses_a_folder(tmp_path):
    from fabsim.app.workbench.calibration_job import write_pose_file
    from fabsim.sim.errors import InputError

    real = tmp_path / "poses" / "pose.json"
    real.parent.mkdir()
    real.write_text("{}")
    link = tmp_path / "pose.json"
    link.symlink_to(real)
    write_pose_file({"matrix": [[1, 0, 0, 0]] * 4}, link)
    assert link.is_symlink() and json.loads(real.read_text())["matrix"][0] == [1, 0, 0, 0]
    with pytest.raises(InputError, match="is a folder"):
        write_pose_file({}, real.parent)
    assert sorted(p.name for p in real.parent.iterdir()) == ["pose.json"]


def test_a_cache_folder_that_is_not_a_folder_is_refused_up_front(work, tmp_path):
    """fit-material's --cache: a pipe (or file) there is found before the first run, not when it is stored."""
    fifo = tmp_path / "cache"
    os.mkfifo(fifo)
    argv = ["fit-material", str(grid_node_csv(work)), "--mold", str(work / "mold.obj"), "--grid", "1",
            "--workers", "1", "--cache", str(fifo), "--out", str(tmp_path / "res")]
    refused(argv, work, tmp_path, [str(fifo)], "named pipe")
