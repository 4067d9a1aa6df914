"""Output folders that never lose a file fabsim did not write.

A run writes its results into a temporary folder and moves them into place only
when everything succeeded, so a failed run leaves nothing behind and an earlier
result stays as it was.

- DIR does not exist: the temporary folder is DIR's hidden sibling and is
  renamed to DIR (one atomic step).
- DIR exists: it must be empty or hold an earlier fabsim result and nothing
  else; anything else (`--out .` in a folder of molds, `--out ~`) is refused
  before the run starts. The temporary folder is made inside DIR (DIR may be a
  mount point, or its parent not writable), the new files are renamed into
  place, the earlier result's files that the new run did not write again are
  removed, and DIR itself is never renamed or removed.

An earlier result is recognised by RESULT_MANIFEST, written last, listing every
file of the result (relative paths). Folders written before the manifest
existed are recognised by their report.json's "files" list. A folder holding
any file neither lists is someone else's: refused, one line naming the file.
While new files replace old ones the manifest lists both, so a run killed
half-way leaves a folder the next run still recognises as fabsim's.

Every OSError while writing or moving (disk full, quota, read-only, a mount
point) is one InputError naming DIR; the temporary folder is removed.
"""
from __future__ import annotations

import json
import os
import shutil
import stat
import uuid
from contextlib import contextmanager
from pathlib import Path

from fabsim.sim.errors import InputError
from fabsim.sim.files import make_parents, os_problem, read_input_text, remove_empty, SETTINGS_FILE_LIMIT

RESULT_MANIFEST = ".fabsim-result.json"
_TMP_PREFIX = ".fabsim-tmp-"


def _walk(root: Path):
    """Every non-folder entry under `root` (links not followed), as relative POSIX paths."""
    stack = [root]
    while stack:
        d = stack.pop()
        with os.scandir(d) as it:
            entries = sorted(it, key=lambda e: e.name)
        for e in entries:
            if e.is_dir(follow_symlinks=False):
                stack.append(Path(e.path))
            else:
                yield Path(e.path).relative_to(root).as_posix()


def _tree_files(root: Path) -> list[str]:
    return sorted(_walk(root))


def _listed(names) -> set[str] | None:
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        return None
    # a listed name may only point into the folder
    if any(n.startswith("/") or ".." in n.split("/") or not n for n in names):
        return None
    return set(names)


def _manifest_files(out_dir: Path) -> set[str] | None:
    """The files an earlier fabsim result in `out_dir` consists of (the manifest, or
    a manifest-less result's report.json "files"); None when neither is readable."""
    for name, key in ((RESULT_MANIFEST, "files"), ("report.json", "files")):
        p = out_dir / name
        if not p.is_file() or p.is_symlink():
            continue
        try:
            data = json.loads(read_input_text(p, "result manifest", SETTINGS_FILE_LIMIT))
        except (InputError, ValueError, RecursionError):
            continue
        files = _listed(data.get(key)) if isinstance(data, dict) else None
        if files is None:
            continue
        if name == "report.json":
            if "pipeline" not in data:
                continue
            files.add("report.json")
        return files | {RESULT_MANIFEST}
    return None


def _previous_result(given, out_dir: Path) -> set[str]:
    """The earlier result's files in the existing folder `out_dir` (empty for an
    empty folder); InputError at the first file fabsim did not write (the walk
    stops there: `--out ~` is refused without reading the whole home folder)."""
    ours = None
    present = set()
    try:
        for name in _walk(out_dir):
            if ours is None:
                ours = _manifest_files(out_dir) or set()
            if name not in ours:
                what = "holds files the earlier fabsim result there did not write" if ours else \
                    "is not empty and not an earlier fabsim result"
                raise InputError(given, f"the output folder {what} (such as {name}); nothing is replaced "
                                 "there: give a new or empty folder")
            present.add(name)
    except OSError as exc:
        raise InputError(given, f"cannot read the output folder ({os_problem(exc)})") from None
    return present


def check_output_dir(out_dir: str | Path) -> Path:
    """Can `out_dir` become a results folder? Returns it resolved, or raises
    InputError naming it: a file of that name is in the way, a file where a
    parent folder must go, no permission to create folders there, or an
    existing folder holding files fabsim did not write (the module doc).

    Checked before a run starts (the CLI) and again when the outputs are
    written: otherwise the answer would come after the whole simulation. Only
    the nearest existing ancestor is probed (a folder made and removed there);
    nothing is created.
    """
    given = out_dir
    out_dir = Path(out_dir).resolve()
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(given, "the output folder's name is taken by a file (give a folder, or remove the file)")
    if out_dir.is_dir():
        _previous_result(given, out_dir)
    anc = out_dir if out_dir.exists() else out_dir.parent
    while not anc.exists():
        anc = anc.parent
    if not anc.is_dir():
        raise InputError(given, f"cannot create the output folder: {anc} is a file")
    probe = anc / f".fabsim-write-check-{os.getpid()}-{uuid.uuid4().hex[:8]}"
    try:
        probe.mkdir()
        probe.rmdir()
    except OSError as exc:
        raise InputError(given, f"cannot write the output folder in {anc} ({os_problem(exc)})") from None
    return out_dir


def _write_manifest(folder: Path, files) -> None:
    """RESULT_MANIFEST in `folder` listing `files`, replaced atomically."""
    tmp = folder / f"{RESULT_MANIFEST}.tmp-{os.getpid()}"
    try:
        tmp.write_text(json.dumps({"fabsim_result": 1, "files": sorted(files)}, indent=1))
        os.replace(tmp, folder / RESULT_MANIFEST)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _remove_old(out_dir: Path, old: set[str], keep: set[str]) -> None:
    """Unlink the earlier result's files the new one does not have, then the folders they leave empty."""
    folders = set()
    for name in sorted(old - keep - {RESULT_MANIFEST}):
        p = out_dir / name
        try:
            if not stat.S_ISDIR(p.lstat().st_mode):
                p.unlink()
        except (FileNotFoundError, NotADirectoryError):  # gone already, or a new file took its folder's name
            pass
        folders.update(q for q in Path(name).parents if str(q) != ".")
    for q in sorted(folders, key=lambda q: -len(q.parts)):
        try:
            (out_dir / q).rmdir()
        except OSError:  # still holds new files
            pass


def _move_in(tmp: Path, out_dir: Path, new: list[str], old: set[str]) -> None:
    """Rename the new files over the old ones. Where a new file's name (or a parent
    folder's) is an earlier result's folder (or file), that earlier entry goes first."""
    for name in new:
        src, dst = tmp / name, out_dir / name
        for q in [*reversed(Path(name).parents), Path(name)]:
            p = out_dir / q
            if str(q) == "." or not os.path.lexists(p):
                continue
            is_dir = p.is_dir() and not p.is_symlink()
            if q != Path(name) and not is_dir:        # an old file where a folder must go
                _remove_old(out_dir, {str(q)} & old, set())
            elif q == Path(name) and is_dir:         # an old folder where a file must go
                _remove_old(out_dir, {n for n in old if n.startswith(f"{q.as_posix()}/")}, set())
        dst.parent.mkdir(parents=True, exist_ok=True)
        os.replace(src, dst)


def _stage_into_existing(tmp: Path, out_dir: Path, old: set[str]) -> list[str]:
    """The new files' names; until the commit's last step the folder's manifest covers
    old, new and staged files, so a run killed in between leaves a folder the next
    run recognises as fabsim's."""
    new = [n for n in _tree_files(tmp) if n != RESULT_MANIFEST]
    staged = {f"{tmp.name}/{n}" for n in [*new, RESULT_MANIFEST]}
    _write_manifest(out_dir, (old | set(new) | staged) - {RESULT_MANIFEST})
    return new


def _commit_into_existing(tmp: Path, out_dir: Path, old: set[str], new: list[str]) -> None:
    _move_in(tmp, out_dir, new, old)
    _remove_old(out_dir, old, set(new))
    shutil.rmtree(tmp)
    _write_manifest(out_dir, new)


@contextmanager
def atomic_output_dir(out_dir: str | Path):
    """Yield a temporary folder; on success its files become `out_dir`'s (the module
    doc), on error it is removed and `out_dir` is left as it was.

    Raises InputError (before yielding) when `out_dir` cannot be a results folder
    (`check_output_dir`), and instead of any OSError from writing or moving the
    results. The folder gets the usual permissions (umask), not a private
    temporary folder's 0700.
    """
    given = out_dir
    out_dir = check_output_dir(out_dir)
    existing = out_dir.is_dir()
    old = _previous_result(given, out_dir) if existing else set()
    created = [] if existing else make_parents(out_dir.parent, str(given))
    tmp = (out_dir / f"{_TMP_PREFIX}{os.getpid()}-{uuid.uuid4().hex[:8]}" if existing
           else out_dir.parent / f".{out_dir.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}")
    try:
        tmp.mkdir()
    except OSError as exc:
        remove_empty(created)
        raise InputError(given, f"cannot create the output folder ({os_problem(exc)})") from None
    try:
        yield tmp
        _write_manifest(tmp, _tree_files(tmp))
        if existing:
            new = _stage_into_existing(tmp, out_dir, old)
        else:
            os.replace(tmp, out_dir)
    except OSError as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        remove_empty(created)
        raise InputError(given, f"cannot write the results ({os_problem(exc)}); nothing was written") from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        remove_empty(created)
        raise
    if existing:
        try:
            _commit_into_existing(tmp, out_dir, old, new)
        except OSError as exc:  # renames within one folder: only a failing disk gets here
            raise InputError(given, f"the results were only partly moved into place ({os_problem(exc)}); "
                             f"the folder's {RESULT_MANIFEST} lists every file of both runs") from None
