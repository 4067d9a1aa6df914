"""Reading a .fabsim archive that may come from anyone: its manifest and its assets
unpacked into a new temporary folder, within fixed limits, or one ProjectError line.

A project is a zip made by Project.save; one that is not (a crafted or broken file)
must not make fabsim write outside the temporary folder, fill the disk or the memory
with a small file that inflates, or end in a traceback. So, before anything is
unpacked, the zip's end record and central directory are checked: the number of
members, each member's and the total inflated size, the manifest's size, plain
relative member names, no links, no encryption, only the compression methods
Project.save writes. The directory can lie about sizes, so unpacking counts the bytes
as they come and stops at the limit. Every failure removes the temporary folder.
"""
from __future__ import annotations

import json
import os
import shutil
import stat
import struct
import tempfile
import zipfile
import zlib
from pathlib import Path, PurePosixPath, PureWindowsPath

from fabsim.sim.errors import FabsimError

MANIFEST = "manifest.json"
ASSETS = "assets/"
# The limits: a project holds a model with its textures, a pose file and four results
# folders (tens of files; the largest a formed sheet's step positions or a print-size
# CMYK pattern, some hundred MB); each limit is far above that and far below what
# fills a disk or the memory.
MAX_MEMBERS = 10_000                  # files and folders in the zip
MAX_DIRECTORY_BYTES = 16 << 20        # the central directory (about 100 bytes a member)
MAX_MEMBER_BYTES = 1 << 30            # 1 GiB unpacked, any one member
MAX_TOTAL_BYTES = 2 << 30             # 2 GiB unpacked, all members together
MAX_MANIFEST_BYTES = 16 << 20         # settings, vents and directions (100k vents: about 7 MB)
COMPRESSIONS = (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED)   # what Project.save writes
CHUNK = 1 << 20
_EOCD = b"PK\x05\x06"                 # the zip's end of central directory record
_ZIP64_LOCATOR = b"PK\x06\x07"
_ZIP64_EOCD = b"PK\x06\x06"
_UNPACK_ERRORS = (zipfile.BadZipFile, zlib.error, EOFError, NotImplementedError, RuntimeError, ValueError,
                  struct.error, OverflowError)


class ProjectError(FabsimError):
    """A project file that cannot be read or written (one clear message)."""


def _mib(n: int) -> str:
    return f"{n / (1 << 20):.0f} MiB"


def _directory_size(fh, path: Path) -> tuple[int, int]:
    """(members, bytes) of the central directory as the zip's end record declares them,
    read before zipfile parses (and holds in memory) the whole directory."""
    fh.seek(0, os.SEEK_END)
    size = fh.tell()
    tail_len = min(size, 22 + 0xFFFF + 20)   # the end record, its longest comment, the zip64 locator
    fh.seek(size - tail_len)
    tail = fh.read(tail_len)
    i = tail.rfind(_EOCD)
    if i < 0 or i + 22 > len(tail):
        raise ProjectError(f"{path}: not a fabsim project (not a zip archive)")
    members, cd_bytes = struct.unpack_from("<H", tail, i + 10)[0], struct.unpack_from("<I", tail, i + 12)[0]
    if members == 0xFFFF or cd_bytes == 0xFFFFFFFF:  # zip64: the real numbers are in its own end record
        if i < 20 or tail[i - 20:i - 16] != _ZIP64_LOCATOR:
            raise ProjectError(f"{path}: not a fabsim project (broken zip64 end record)")
        fh.seek(struct.unpack_from("<Q", tail, i - 20 + 8)[0])
        rec = fh.read(56)
        if len(rec) < 56 or rec[:4] != _ZIP64_EOCD:
            raise ProjectError(f"{path}: not a fabsim project (broken zip64 end record)")
        members, cd_bytes = struct.unpack_from("<QQ", rec, 32)
    return members, cd_bytes


def _check_name(name: str, path: Path) -> None:
    """A member name Project.save could have written: relative, '/'-separated, no '..'."""
    p = PurePosixPath(name)
    if (not name or "\\" in name or "\x00" in name or p.is_absolute() or PureWindowsPath(name).drive
            or ".." in p.parts):
        raise ProjectError(f"{path}: member {shown(name)} is not a plain relative name inside the project")


def check_directory(z: zipfile.ZipFile, path: Path) -> None:
    """Each member's name, kind, method and declared size, and the totals, against the limits
    (also on a project being saved: one that could not be opened again is not written)."""
    infos = z.infolist()
    if len(infos) > MAX_MEMBERS:
        raise ProjectError(f"{path}: {len(infos)} members, more than a project holds (limit {MAX_MEMBERS})")
    total = 0
    for info in infos:
        name = info.filename
        _check_name(name, path)
        if info.flag_bits & 0x1:
            raise ProjectError(f"{path}: member {shown(name)} is encrypted (fabsim projects are not)")
        if info.compress_type not in COMPRESSIONS:
            raise ProjectError(f"{path}: member {shown(name)} uses compression method {info.compress_type}, "
                               "which fabsim projects do not (stored or deflated only)")
        kind = stat.S_IFMT(info.external_attr >> 16)
        if kind and kind not in (stat.S_IFREG, stat.S_IFDIR):
            raise ProjectError(f"{path}: member {shown(name)} is a link or a special file, not a plain file")
        limit = MAX_MANIFEST_BYTES if name == MANIFEST else MAX_MEMBER_BYTES
        if info.file_size > limit:
            raise ProjectError(f"{path}: member {shown(name)} unpacks to {_mib(info.file_size)}, "
                               f"more than a project holds (limit {_mib(limit)})")
        total += info.file_size
    if total > MAX_TOTAL_BYTES:
        raise ProjectError(f"{path}: unpacks to {_mib(total)}, more than a project holds "
                           f"(limit {_mib(MAX_TOTAL_BYTES)})")


def _open_zip(fh, path: Path) -> zipfile.ZipFile:
    members, cd_bytes = _directory_size(fh, path)
    if members > MAX_MEMBERS:
        raise ProjectError(f"{path}: {members} members, more than a project holds (limit {MAX_MEMBERS})")
    if cd_bytes > MAX_DIRECTORY_BYTES:
        raise ProjectError(f"{path}: its zip directory takes {_mib(cd_bytes)}, more than a project's "
                           f"(limit {_mib(MAX_DIRECTORY_BYTES)})")
    try:
        z = zipfile.ZipFile(fh)
    except (*_UNPACK_ERRORS, OSError) as exc:
        raise ProjectError(f"{path}: not a fabsim project ({_reason(exc)})") from None
    check_directory(z, path)
    return z


def _reason(exc: BaseException) -> str:
    text = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
    return " ".join(text.split())[:120]


def shown(v) -> str:
    """A value as an error line quotes it: its repr, cut short (a manifest can hold anything)."""
    r = repr(v)
    return r if len(r) <= 60 else r[:57] + "..."


def _read_manifest(z: zipfile.ZipFile, path: Path) -> dict:
    try:
        info = z.getinfo(MANIFEST)
    except KeyError:
        raise ProjectError(f"{path}: not a fabsim project (no {MANIFEST})") from None
    try:
        with z.open(info) as fh:
            data = fh.read(MAX_MANIFEST_BYTES + 1)
    except _UNPACK_ERRORS as exc:
        raise ProjectError(f"{path}: {MANIFEST} is corrupt ({_reason(exc)})") from None
    if len(data) > MAX_MANIFEST_BYTES:
        raise ProjectError(f"{path}: {MANIFEST} is larger than {_mib(MAX_MANIFEST_BYTES)}")
    try:
        m = json.loads(data.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise ProjectError(f"{path}: {MANIFEST} is not UTF-8 text (byte {exc.start})") from None
    except json.JSONDecodeError as exc:
        raise ProjectError(f"{path}: {MANIFEST} is not JSON ({exc.msg}, line {exc.lineno} column {exc.colno})") from None
    except RecursionError:
        raise ProjectError(f"{path}: {MANIFEST} is nested too deeply to be a project's manifest") from None
    except ValueError as exc:  # e.g. a number of more digits than Python converts
        raise ProjectError(f"{path}: {MANIFEST} is not JSON this fabsim reads ({_reason(exc)})") from None
    if not isinstance(m, dict):
        raise ProjectError(f"{path}: {MANIFEST} is not a table of keys (a {type(m).__name__})")
    return m


def _unpack_member(z: zipfile.ZipFile, info: zipfile.ZipInfo, work: Path, budget: int, path: Path) -> int:
    """Write one member under `work`, counting its bytes as they come (the directory may
    have said fewer); the bytes written."""
    dest = work / PurePosixPath(info.filename)
    if not Path(os.path.realpath(dest)).is_relative_to(Path(os.path.realpath(work))):
        raise ProjectError(f"{path}: member {shown(info.filename)} is not a plain relative name inside the project")
    if info.is_dir():
        dest.mkdir(parents=True, exist_ok=True)
        return 0
    dest.parent.mkdir(parents=True, exist_ok=True)
    limit = min(info.file_size, MAX_MEMBER_BYTES, budget)
    written = 0
    with z.open(info) as src, open(dest, "xb") as out:
        while chunk := src.read(CHUNK):
            written += len(chunk)
            if written > limit:
                raise ProjectError(f"{path}: member {shown(info.filename)} unpacks to more than "
                                   f"{'its zip directory says' if limit == info.file_size else 'a project holds'}")
            out.write(chunk)
    return written


def unpack(path: Path, prefix: str, check=None) -> tuple[dict, Path]:
    """The manifest of the .fabsim file `path` (a dict, passed to `check` before anything
    is unpacked: it raises ProjectError for one this fabsim does not read) and a new
    temporary folder (named `prefix`...) holding its assets/; ProjectError otherwise,
    with nothing left behind."""
    try:
        st = os.stat(path)
    except OSError as exc:
        raise ProjectError(f"{path}: cannot read the project ({_reason(exc)})") from None
    if not stat.S_ISREG(st.st_mode):
        raise ProjectError(f"{path}: not a fabsim project (a {'folder' if stat.S_ISDIR(st.st_mode) else 'special file'}, "
                           "not a file)")
    try:
        fh = open(path, "rb")
    except OSError as exc:
        raise ProjectError(f"{path}: cannot read the project ({_reason(exc)})") from None
    with fh:
        try:
            z = _open_zip(fh, path)
        except OSError as exc:
            raise ProjectError(f"{path}: cannot read the project ({_reason(exc)})") from None
        with z:
            m = _read_manifest(z, path)
            if check is not None:
                check(m)
            work = Path(tempfile.mkdtemp(prefix=prefix))
            try:
                budget = MAX_TOTAL_BYTES
                for info in z.infolist():
                    if info.filename.startswith(ASSETS):
                        budget -= _unpack_member(z, info, work, budget, path)
            except ProjectError:
                shutil.rmtree(work, ignore_errors=True)
                raise
            except FileExistsError as exc:
                shutil.rmtree(work, ignore_errors=True)
                raise ProjectError(f"{path}: member {shown(Path(exc.filename).relative_to(work).as_posix())} "
                                   "is in the project twice") from None
            except OSError as exc:
                shutil.rmtree(work, ignore_errors=True)
                raise ProjectError(f"{path}: cannot unpack the project ({_reason(exc)})") from None
            except _UNPACK_ERRORS as exc:
                shutil.rmtree(work, ignore_errors=True)
                raise ProjectError(f"{path}: the project is corrupt ({_reason(exc)})") from None
            except BaseException:
                shutil.rmtree(work, ignore_errors=True)
                raise
    return m, work


def inside(work: Path, rel, where: str) -> Path:
    """The manifest's path `rel` (key `where`) in the unpacked project `work`; ValueError
    unless it is a relative path that stays inside (not absolute, no '..', no link out).
    The words are the same whether or not anything is there outside: nothing outside
    is looked at."""
    bad = ValueError(f"{where}: {shown(rel)} is not a path inside the project")
    if not isinstance(rel, str) or not rel or "\\" in rel or "\x00" in rel:
        raise bad
    p = PurePosixPath(rel)
    if p.is_absolute() or PureWindowsPath(rel).drive or ".." in p.parts:
        raise bad
    full = work / p
    if not Path(os.path.realpath(full)).is_relative_to(Path(os.path.realpath(work))):
        raise bad
    return full
