"""Files named by options: bounded reads from regular files, and single output
files replaced atomically (output folders: sim/outputs.py).

Reading: an option's file must be a regular file (not a device, a FIFO or a
folder: `/dev/zero` would be read forever) no larger than the limit given for
its kind; it is opened non-blocking and checked on the open descriptor, so a
FIFO swapped in after a check cannot hang the run.

Writing: a file option (`--log`, `--screenshot`) may name a new file or an
existing regular file (a link is followed to its target, which must be one);
anything else (a folder, a device, a socket) is refused before the job starts.
The file is written under a temporary name beside its target and renamed over
it when complete, so a failed or killed write leaves the old file as it was.
"""
from __future__ import annotations

import os
import stat
import uuid
from contextlib import contextmanager
from pathlib import Path
from typing import Callable

from fabsim.sim.errors import InputError

MIB = 1024 * 1024
# the documented limits (README, "Output folders and file options"): far above any real file of
# the kind, far below what would exhaust memory
SETTINGS_FILE_LIMIT = 16 * MIB      # JSON: vents, pose, markers, directions, report.json
TABLE_FILE_LIMIT = 64 * MIB         # CSV: fit-material measurements
SCAN_FILE_LIMIT = 256 * MIB         # point clouds: device calibrate
PROFILE_FILE_LIMIT = 64 * MIB       # ICC profiles

_KINDS = ((stat.S_ISREG, "a file"), (stat.S_ISDIR, "a folder"), (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISFIFO, "a named pipe"), (stat.S_ISSOCK, "a socket"))


def kind_of(mode: int) -> str:
    """'a file', 'a folder', 'a character device', ... for an st_mode."""
    return next((name for test, name in _KINDS if test(mode)), "not a regular file")


def os_problem(exc: OSError) -> str:
    """The reason of an OSError in a few words ('No space left on device')."""
    return exc.strerror or " ".join(str(exc).split()) or type(exc).__name__


def _size_text(n: int) -> str:
    return f"{n / MIB:.0f} MiB" if n >= MIB else f"{n} bytes"


def check_input_file(path: str | Path, what: str, limit: int) -> Path:
    """`path` if it is a regular file of at most `limit` bytes, else InputError
    naming it (missing, a folder, a device, too large). For readers that open
    the file themselves (PIL, trimesh); read_input_bytes also checks what it opened."""
    p = Path(path)
    try:
        st = p.stat()
    except FileNotFoundError:
        raise InputError(p, f"{what} not found") from None
    except OSError as exc:
        raise InputError(p, f"cannot read the {what} ({os_problem(exc)})") from None
    _check_stat(p, st, what, limit)
    return p


def _check_stat(p: Path, st: os.stat_result, what: str, limit: int) -> None:
    if not stat.S_ISREG(st.st_mode):
        raise InputError(p, f"the {what} is {kind_of(st.st_mode)}, not a regular file")
    if st.st_size > limit:
        raise InputError(p, f"the {what} is {st.st_size:,} bytes, over the limit of {_size_text(limit)}")


def read_input_bytes(path: str | Path, what: str, limit: int) -> bytes:
    """The bytes of the regular file `path`, at most `limit` of them; InputError
    naming the file otherwise (see the module doc)."""
    p = check_input_file(path, what, limit)
    try:
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        raise InputError(p, f"cannot read the {what} ({os_problem(exc)})") from None
    with os.fdopen(fd, "rb") as fh:
        try:
            _check_stat(p, os.fstat(fd), what, limit)  # what was opened, not what was looked at
            data = fh.read(limit + 1)
        except OSError as exc:
            raise InputError(p, f"cannot read the {what} ({os_problem(exc)})") from None
    if len(data) > limit:  # it grew after the check
        raise InputError(p, f"the {what} is over the limit of {_size_text(limit)}")
    return data


def read_input_text(path: str | Path, what: str, limit: int = SETTINGS_FILE_LIMIT,
                    encoding: str = "utf-8") -> str:
    """read_input_bytes decoded; a file that is not text of `encoding` is an InputError."""
    data = read_input_bytes(path, what, limit)
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as exc:
        raise InputError(path, f"the {what} is not UTF-8 text ({exc.reason} at byte {exc.start})") from None


def check_output_file(path: str | Path, option: str, ours: Callable[[Path], bool] | None = None,
                      what: str = "a file fabsim writes") -> Path:
    """The file an output option will replace: `path` with links followed.
    InputError naming the option and the path when it is (or its target is) not
    a regular file, when its folder cannot hold it, or, with `ours`, when an
    existing file fails `ours(target)` (is not one fabsim wrote)."""
    given = f"{option} {path}"
    target = Path(os.path.realpath(path))
    try:
        st = target.stat()
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise InputError(given, f"cannot write there ({os_problem(exc)})") from None
    if st is not None and not stat.S_ISREG(st.st_mode):
        raise InputError(given, f"is {kind_of(st.st_mode)}; give the name of a regular file to write")
    if st is not None and ours is not None and not ours(target):
        raise InputError(given, f"the file exists and is not {what}; give a new file name (nothing was written)")
    folder = target.parent
    while not folder.exists():
        folder = folder.parent
    if not folder.is_dir():
        raise InputError(given, f"cannot create the file's folder: {folder} is a file")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise InputError(given, f"cannot write in {folder} (permission denied)")
    return target


def temp_name(target: Path) -> Path:
    """A fresh hidden name beside `target` (same folder, so the rename is atomic)."""
    return target.parent / f".{target.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}"


def replace_file(tmp: Path, target: Path, given: str, kept: str = "nothing was replaced") -> None:
    """Rename `tmp` over `target`, unless the target has become something else than
    a regular file meanwhile; InputError naming `given` then, or when the rename
    fails (`kept` says what became of `tmp`, which the caller removes or keeps)."""
    try:
        st = os.stat(target)
    except FileNotFoundError:
        st = None
    if st is not None and not stat.S_ISREG(st.st_mode):
        raise InputError(given, f"is now {kind_of(st.st_mode)}; {kept}")
    try:
        os.replace(tmp, target)
    except OSError as exc:
        raise InputError(given, f"cannot write the file ({os_problem(exc)}); {kept}") from None


def _umask_mode() -> int:
    """0o666 less the process' umask (read by setting it, so set it back at once)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def _settle(tmp: Path, mode: int) -> None:
    """`tmp` with the mode the replaced file had (a new file: the umask's, not a
    temporary file's private 0600), its content on disk before the rename."""
    os.chmod(tmp, mode)
    with open(tmp, "rb") as fh:
        os.fsync(fh.fileno())


@contextmanager
def atomic_output_file(path: str | Path, option: str, ours: Callable[[Path], bool] | None = None):
    """Yield a temporary path beside `path`'s target (check_output_file); when
    the block ends normally it replaces the target (keeping the target's mode),
    otherwise it is removed and the target stays as it was. An OSError in the
    block (disk full, ...) becomes one InputError naming the option."""
    given = f"{option} {path}"
    target = check_output_file(path, option, ours)
    try:
        mode = stat.S_IMODE(os.stat(target).st_mode)
    except FileNotFoundError:
        mode = _umask_mode()
    created = make_parents(target.parent, given)
    tmp = temp_name(target)
    try:
        yield tmp
        if tmp.exists():
            _settle(tmp, mode)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        remove_empty(created)
        raise InputError(given, f"cannot write the file ({os_problem(exc)}); nothing was written") from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        remove_empty(created)
        raise
    try:
        replace_file(tmp, target, given)
    except InputError:
        tmp.unlink(missing_ok=True)
        remove_empty(created)
        raise


def make_parents(folder: Path, given: str) -> list[Path]:
    """mkdir -p `folder`; the folders it created, deepest last (for remove_empty)."""
    missing = []
    p = folder
    while not p.exists():
        missing.append(p)
        p = p.parent
    created = []
    for p in reversed(missing):
        try:
            p.mkdir()
        except FileExistsError:
            continue
        except OSError as exc:
            remove_empty(created)
            raise InputError(given, f"cannot create the folder {p} ({os_problem(exc)})") from None
        created.append(p)
    return created


def remove_empty(created: list[Path]) -> None:
    """Remove the folders make_parents created, deepest first, while they are empty."""
    for p in reversed(created):
        try:
            p.rmdir()
        except OSError:  # not empty (someone else's now) or gone: leave it
            return
