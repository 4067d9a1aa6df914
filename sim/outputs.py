"""Atomic output folders: a run writes into a temporary sibling of DIR and
renames it into place only when everything succeeded, so a failed run leaves
nothing behind (and never half-overwrites an earlier result)."""
from __future__ import annotations

import os
import shutil
import uuid
from contextlib import contextmanager
from pathlib import Path

from fabsim.sim.errors import InputError


def check_output_dir(out_dir: str | Path) -> Path:
    """Can `out_dir` become a results folder? Returns it resolved, or raises
    InputError naming it: a file of that name is in the way, a file where a
    parent folder must go, or no permission to create folders there.

    Checked before a run starts (the CLI) and again when the outputs are
    written: otherwise the answer would come after the whole simulation. Only
    the nearest existing ancestor is probed (a folder made and removed there);
    nothing is created.
    """
    given = out_dir
    out_dir = Path(out_dir).resolve()
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(given, "the output folder's name is taken by a file (give a folder, or remove the file)")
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
        raise InputError(given, f"cannot write the output folder in {anc} ({exc.strerror or exc})") from None
    return out_dir


@contextmanager
def atomic_output_dir(out_dir: str | Path):
    """Yield a temporary folder; on success it replaces `out_dir`, on error it is removed.

    Raises InputError (before yielding) when `out_dir` cannot be a folder
    (`check_output_dir`). The folder gets the usual permissions (umask), not
    a private temporary folder's 0700.
    """
    given = out_dir
    out_dir = check_output_dir(out_dir)
    tmp = out_dir.parent / f".{out_dir.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}"
    try:
        out_dir.parent.mkdir(parents=True, exist_ok=True)
        tmp.mkdir()
    except OSError as exc:
        raise InputError(given, f"cannot create the output folder ({exc.strerror or exc})") from None
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = None
    if out_dir.exists():
        old = out_dir.parent / f".{out_dir.name}.old-{os.getpid()}"
        os.replace(out_dir, old)
    os.replace(tmp, out_dir)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
