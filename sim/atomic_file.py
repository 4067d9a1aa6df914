"""Replacing one file atomically: the new content goes to a temporary file in the
target's own folder (a rename across file systems would copy) and is renamed over
the target only once it is complete and on disk, so a crash or a full disk never
leaves a half-written file, and never loses the previous one.

The target is the file a link names (a project kept as a symlink into a synced
folder stays a link, its target gets the new content) and keeps its permission
bits; a new file gets the ones the umask gives every other file the user makes
(not a temporary file's private 0600).
"""
from __future__ import annotations

import os
import stat
import tempfile
from contextlib import contextmanager
from pathlib import Path


def _umask_mode() -> int:
    """0o666 less the process' umask (read by setting it, so set it back at once)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def replace_target(path: str | Path) -> Path:
    """The file a write to `path` replaces: `path` itself, or what its links lead to."""
    return Path(os.path.realpath(path))


@contextmanager
def atomic_file(path: str | Path):
    """Yield a temporary path beside the file `path` names (its link followed); when the
    block ends without an error that file becomes the target, with the target's old
    permission bits (or the umask's for a new file); on an error it is removed and the
    target stays as it was."""
    target = replace_target(path)
    try:
        mode = stat.S_IMODE(os.stat(target).st_mode)
    except FileNotFoundError:
        mode = _umask_mode()
    fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name[:64]}.", suffix=".tmp", dir=target.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        os.chmod(tmp, mode)
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    try:  # the rename itself on disk too (where a folder can be opened: not on Windows)
        dfd = os.open(target.parent, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(dfd)
    except OSError:
        pass
    finally:
        os.close(dfd)
