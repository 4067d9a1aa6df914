"""Loading a thermoforming mold: file -> validated, placed, closed triangle mesh
with its colour source (texture + UVs, vertex colours, or a 'top' projection).

The simulation needs a real closed surface (signed distance field, vents,
genus-0 check), so vertices are merged by position (OBJ/GLB split them along
UV seams), degenerate faces are dropped, an open base (as 3D scans have) is
capped, a ragged one first cut flat (sim/base_cut.py), and small holes elsewhere
are filled. The base is judged standing on the up axis, before the finer tilt.
Every way an input can be wrong raises `InputError(path, problem)`.

Units: mm after loading; z is up; the mold rests on the bed (min z = 0) with its
xy bounding box centred on the work area's centre (0, 0) plus an offset.
Placement order: units and scale, then the up axis (the file's axis `up` turned
to +z: a quarter or half turn), then the finer rotation (tilt), then the offset.
"""
from __future__ import annotations

import math
import re
import warnings
from dataclasses import dataclass, field
from dataclasses import replace as dataclass_replace
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import breadth_first_order, connected_components

from fabsim import _core
from fabsim.sim import base_cut, physics_mesh, resource_guard
from fabsim.sim.errors import InputError
from fabsim.sim.resource_guard import IMAGE_MAX_PIXELS, image_pixels_ok

MESH_SUFFIXES = (".obj", ".ply", ".stl", ".off", ".glb", ".gltf")
UNIT_SCALE_MM = {"mm": 1.0, "cm": 10.0, "m": 1000.0, "in": 25.4}
PROJECTIONS = ("top",)
# the file's axis that becomes the machine's up (+z), as --up names it
UP_AXES = {"z": (0.0, 0.0, 1.0), "-z": (0.0, 0.0, -1.0), "y": (0.0, 1.0, 0.0), "-y": (0.0, -1.0, 0.0),
           "x": (1.0, 0.0, 0.0), "-x": (-1.0, 0.0, 0.0)}
# glTF 2.0 (§3.4 of its specification) is Y-up; the other formats carry no convention: z
Y_UP_SUFFIXES = (".glb", ".gltf")
UP_DEFAULT_TEXT = "z; glTF/GLB: y"
UP_HELP = ("the model file's axis that points up (turned to +z before --rotate's finer tilt; Y-up modelling "
           "tools and scans: y)")
SIMPLIFY_HELP = ("use the full mesh for the physics: by default a mesh far finer than the physics samples it "
                 "(big scans) is simplified for it, the colour still looked up on the full mesh")
FIT_HELP = ("scale the model to the largest size that fits the work area (thermoforming) or the film "
            "(hydrographics), after --units and --scale")
# A boundary loop is an "open base" when all its vertices are this close to the bed.
BASE_TOLERANCE_MM = 0.5
# A hole elsewhere is filled when its patch is at most this part of the bounding-box
# diagonal squared (60 mm figure: about 80 mm², a 10 mm wide hole); a larger one is a
# missing part of the model, not a scanner's missed spot, and is refused.
HOLE_MAX_AREA_FRACTION = 0.01
# more filled holes than this are reported in one warning (the largest named)
FILLED_HOLES_LISTED = 5
# decoding a texture: PIL's buffer, its RGB conversion and our copy, and the
# float images the pattern samples from it
DECODED_BYTES_PER_PIXEL = 40
# a model larger than this is a unit mistake or a corrupt coordinate (1e308 would
# overflow every area and volume computed from it)
MAX_EXTENT_MM = 1e7
# a model's largest extent in mm outside this range suggests other units (units_remark), and
# the units that bring it into the second are suggested
UNITS_PLAUSIBLE_MM = (1.0, 2000.0)
UNITS_LIKELY_MM = (10.0, 1000.0)
# The footprint must keep this far inside the work square in total (half per side).
WORK_AREA_MARGIN_MM = 2.0


@dataclass
class MoldMesh:
    """A closed, outward-oriented mold surface in mm, placed on the bed.

    vertices       (n,3) float64 mm, merged by position (no UV-seam splits)
    faces          (m,3) int32, counter-clockwise seen from outside
    corner_uv      (m,3,2) float64 per face-corner UV (OBJ convention: v = 1 is
                   image row 0), or None
    texture        (H,W,3) uint8 RGB, or None
    vertex_colors  (n,3) uint8 RGB, or None
    projection     'top' when `texture` is projected straight down over the
                   mold's xy bounding box (no UVs), else None
    source         the file it came from
    open_base_loops  how many boundary loops on the base were capped
    capped_faces   (m,) bool, True for faces added to close an open base
    genus          sum of the genera of the closed components
    up             the file's axis turned to +z (UP_AXES)
    notes          what loading noticed (welded, capped, projected, ignored, blank)
    warnings       the notes that are warnings (a blank pattern ahead, UVs ignored)
    triangles_in   the triangles of the closed full-resolution surface
    physics_reason why the physics uses these triangles (simplified or not: physics_mesh)
    full           the full-resolution MoldMesh colour is looked up on when this one is
                   simplified for the physics, else None (full_resolution_site)
    """

    vertices: np.ndarray
    faces: np.ndarray
    corner_uv: np.ndarray | None
    texture: np.ndarray | None
    vertex_colors: np.ndarray | None
    projection: str | None
    source: str
    open_base_loops: int
    capped_faces: np.ndarray
    genus: int
    units: str = "mm"
    up: str = "z"           # the file's axis that was turned to +z
    degenerate_faces_removed: int = 0
    base_cut_mm: float | None = None  # the height cut off an open, ragged base (sim/base_cut.py), or None
    colour_source: str = "none"  # 'uv-texture' | 'vertex-colors' | 'top-projection' | 'none'
    notes: list[str] = field(default_factory=list)      # every remark of the loading, in order
    warnings: list[str] = field(default_factory=list)   # those of `notes` the user should act on
    triangles_in: int = 0
    physics_reason: str = "not simplified"
    full: MoldMesh | None = None
    # (this mesh's MeshBVH, built at the first colour lookup on it, and the translation (3,)
    # move_mold applied since: a big scan's tree is not rebuilt for a move)
    own_bvh: tuple | None = field(default=None, repr=False)

    @property
    def bounds(self) -> np.ndarray:
        """(2,3) min and max corner in mm."""
        return np.stack([self.vertices.min(axis=0), self.vertices.max(axis=0)])


# --------------------------------------------------------------------------- reading


def read_texture(path: str | Path) -> np.ndarray:
    """RGB uint8 (H,W,3) from an image file, or InputError naming that file."""
    from PIL import Image, UnidentifiedImageError

    p = Path(path)
    if not p.is_file():
        raise InputError(p, "texture is a folder, not an image file" if p.is_dir() else "texture file not found")
    try:
        with warnings.catch_warnings():
            # the header is checked against our own, lower limit below; PIL's warning
            # would be a second line on stderr
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(p) as im:
                image_pixels_ok(p, *im.size)
                resource_guard.check([resource_guard.Need(
                    f"texture {p.name} ({im.size[0]} x {im.size[1]} pixels)", im.size[0] * im.size[1], "pixels",
                    DECODED_BYTES_PER_PIXEL, indexed=False)])
                im.load()
                rgb = np.asarray(im.convert("RGB"), dtype=np.uint8)
    except Image.DecompressionBombError as exc:  # over twice PIL's limit: refused while reading the header
        n = re.search(r"\((\d+) pixels\)", str(exc))
        size = f"{int(n.group(1)) / 1e6:.0f} Mpx" if n else "more pixels than PIL opens"
        raise InputError(p, f"image of {size} is over the limit of {IMAGE_MAX_PIXELS / 1e6:.0f} Mpx (8192 x 8192); "
                            "scale it down") from None
    except (UnidentifiedImageError, OSError, ValueError) as exc:
        raise InputError(p, f"cannot read texture image ({exc.__class__.__name__}: {exc})") from None
    if rgb.ndim != 3 or rgb.shape[0] < 1 or rgb.shape[1] < 1:
        raise InputError(p, "texture image is empty")
    return np.ascontiguousarray(rgb)


# the old private name, still called by MultiImmersionInputs.validate (whose move to
# sim/hydrographics/inputs.py is another branch's): drop it once that calls read_texture
_read_texture = read_texture


def _material_image(visual) -> np.ndarray | None:
    """The diffuse/base-colour image of a trimesh TextureVisuals, or None.

    trimesh invents a 2x2 grey placeholder when a file has UVs but no material
    (spot's OBJ): that is no texture, not a grey one.
    """
    mat = getattr(visual, "material", None)
    if mat is None:
        return None
    img = getattr(mat, "baseColorTexture", None)
    if img is None:
        img = getattr(mat, "image", None)
    if img is None:
        return None
    if img.size[0] * img.size[1] <= 4:
        return None
    return np.ascontiguousarray(np.asarray(img.convert("RGB"), dtype=np.uint8))


# --------------------------------------------------------------------------- files a model names


def reader_path(model_path: str | Path, name: str) -> Path | None:
    """The file the mesh reader opens for a name the model gives (an OBJ's mtllib
    and the map_* of its .mtl, a glTF's buffer and image uri), or None when it
    finds none.

    This is trimesh's FilePathResolver.get, the resolver trimesh.load makes for
    a file: rooted at the MODEL's folder (also for the textures an .mtl in a
    subfolder names), it tries the name as written, then without a leading '/',
    then its bare file name, and takes a file only inside that folder or below
    (an absolute path or '../' elsewhere is refused). The path returned is under
    the model's folder as given (normalised, symlinks kept), so that whoever
    copies the model keeps the layout the reader needs.
    """
    import os

    import trimesh

    resolver = trimesh.resolvers.FilePathResolver(str(model_path))
    for candidate in (name.strip(), name.strip().lstrip("/"), os.path.split(name)[-1]):
        if not candidate:
            continue
        try:
            resolver.absolute(candidate)  # (ValueError: outside the model's folder)
        except ValueError:
            continue
        p = Path(os.path.normpath(os.path.join(resolver.parent, candidate.strip())))
        if p.exists():
            return p
    return None


def _not_found(model: Path, name: str, what: str, who: str) -> InputError:
    """The InputError for a file the reader does not find: named where the model says it
    is, and where the reader looks. The same words whether or not a file is there outside
    the model's folder (a model from someone else must not tell what exists elsewhere)."""
    return InputError(model.parent / name.strip(), f"{what} not found in the folder of {model.name} or below "
                                                   f"({who}): the mesh reader takes only files there")


def _gltf_json(path: Path) -> dict | None:
    """The JSON of a .gltf, or of a .glb's first chunk; None when it is not one
    (the mesh reader then says why)."""
    import json
    import struct

    try:
        data = path.read_bytes()
        if path.suffix.lower() == ".glb":
            if len(data) < 20 or data[:4] != b"glTF":
                return None
            length, kind = struct.unpack_from("<I4s", data, 12)
            if kind != b"JSON":
                return None
            data = data[20:20 + length]
        tree = json.loads(data.decode("utf-8"))
    except (OSError, ValueError, struct.error):
        return None
    return tree if isinstance(tree, dict) else None


def _gltf_uris(tree: dict) -> list[tuple[str, int, str]]:
    """(kind 'buffer' | 'image', index, uri) of a glTF's external files (not data: URIs)."""
    out = []
    for kind, key in (("buffer", "buffers"), ("image", "images")):
        items = tree.get(key)
        for i, item in enumerate(items if isinstance(items, list) else []):
            uri = item.get("uri") if isinstance(item, dict) else None
            if isinstance(uri, str) and uri.strip() and not uri.startswith("data:"):
                out.append((kind, i, uri))
    return out


def _gltf_base_colour_images(tree: dict) -> set[int]:
    """Indices of the images the materials use as base colour (the colour source)."""
    textures = tree.get("textures") if isinstance(tree.get("textures"), list) else []
    out = set()
    for mat in tree.get("materials") if isinstance(tree.get("materials"), list) else []:
        ref = ((mat or {}).get("pbrMetallicRoughness") or {}).get("baseColorTexture") if isinstance(mat, dict) else None
        t = ref.get("index") if isinstance(ref, dict) else None
        if isinstance(t, int) and 0 <= t < len(textures) and isinstance(textures[t], dict):
            src = textures[t].get("source")
            if isinstance(src, int):
                out.add(src)
    return out


def _check_gltf_files(path: Path, check_images: bool = True) -> None:
    """A glTF's external buffers and images must be there (the reader fails on a
    missing buffer with a bare file name, and drops a missing image without a
    word: the mold would be simulated blank); the base-colour images must be
    readable. check_images False: a --texture replaces the file's own.
    Raises InputError naming the missing or broken file."""
    tree = _gltf_json(path)
    if tree is None:
        return
    colour = _gltf_base_colour_images(tree)
    for kind, i, uri in _gltf_uris(tree):
        if kind == "image" and not check_images:
            continue
        p = reader_path(path, uri)
        what = "buffer file" if kind == "buffer" else "image file"
        if p is None:
            raise _not_found(path, uri, what, f"uri of {kind}s[{i}] in {path.name}")
        if kind == "image" and i in colour:
            read_texture(p)


def external_files(path: str | Path) -> list[Path]:
    """The files besides the model itself that the reader takes from disk, where it
    finds them (reader_path): an OBJ's mtllib files and the map_* textures they
    name (also maps fabsim does not read: they belong to the model), a glTF's
    buffers and images. Files it does not find are left out (loading the model
    names them). Order of appearance, no repeats."""
    import re

    path = Path(path)
    out: list[Path] = []
    suffix = path.suffix.lower()
    if suffix == ".obj":
        try:
            text = path.read_text(errors="replace")
        except OSError:
            return out
        for m in re.finditer(r"^\s*mtllib\s+(.+?)\s*$", text, re.M):
            mtl = reader_path(path, m.group(1))
            if mtl is None or not mtl.is_file():
                continue
            out.append(mtl)
            try:
                mtext = mtl.read_text(errors="replace")
            except OSError:
                continue
            for t in re.finditer(r"^\s*map_\w+\s+(?:-\S+\s+\S+\s+)*(.+?)\s*$", mtext, re.M):
                tex = reader_path(path, t.group(1))
                if tex is not None and tex.is_file():
                    out.append(tex)
    elif suffix in (".gltf", ".glb"):
        tree = _gltf_json(path)
        for _, _, uri in _gltf_uris(tree or {}):
            p = reader_path(path, uri)
            if p is not None and p.is_file():
                out.append(p)
    seen: set[Path] = set()
    return [p for p in out if not (p in seen or seen.add(p))]


def _check_obj_materials(path: Path) -> None:
    """An OBJ's material libraries and their diffuse textures must be there and
    readable: trimesh drops a missing one with a log message, and the mold would
    be simulated blank (the pattern printed white) without a word.

    Only `mtllib` and `map_Kd` matter (the colour source); other maps are not
    read. Raises InputError naming the missing or broken file and who named it.
    """
    import re

    try:
        text = path.read_bytes()
    except OSError:
        return  # _load_trimesh says why it cannot be read
    for m in re.finditer(rb"^[ \t]*mtllib[ \t]+(.+?)[ \t]*\r?$", text, re.M):
        name = m.group(1).decode("utf-8", "replace")
        mtl = reader_path(path, name)
        if mtl is None or not mtl.is_file():
            several = name.split()
            if len(several) > 1 and all((path.parent / n).is_file() for n in several):
                raise InputError(path, f"mtllib names {len(several)} material libraries ({name}): the reader takes "
                                       "one; merge them into one .mtl")
            if mtl is not None:
                raise InputError(mtl, f"material library is a folder, not a file (mtllib of {path.name})")
            raise _not_found(path, name, "material library", f"mtllib of {path.name}")
        try:
            mtext = mtl.read_text(errors="replace")
        except OSError as exc:
            raise InputError(mtl, f"cannot read material library ({exc.strerror or exc})") from None
        material = "?"
        for line in mtext.splitlines():
            parts = line.split()
            if len(parts) >= 2 and parts[0] == "newmtl":
                material = parts[1]
            elif len(parts) >= 2 and parts[0] == "map_Kd":
                rest = line.split(None, 1)[1].strip()
                if parts[1].startswith("-"):  # -s, -o, -clamp ...: trimesh drops such a texture, and -s/-o move the UVs
                    raise InputError(mtl, f"map_Kd of material '{material}' has options ({rest}), which are not "
                                          "read: give the plain file name, or the texture with --texture")
                tex = reader_path(path, rest)  # (from the OBJ's folder, as the reader looks)
                if tex is None:
                    hint = "; write the path with / (it has Windows \\ separators)" if "\\" in rest else ""
                    if mtl.parent != path.parent:
                        hint += f"; the reader looks for it from the folder of {path.name}, not of {mtl.name}"
                    raise _not_found(path, rest, "texture file", f"map_Kd of material '{material}' in {mtl.name}{hint}")
                read_texture(tex)


def read_mesh_file(path: str | Path):
    """trimesh.load(path, force="mesh", process=False), also for text meshes that
    are not UTF-8: trimesh guesses their encoding with charset_normalizer, which
    fabsim does not need; the geometry is ASCII, so the bytes are read as Latin-1
    (which never fails). No validation: trimesh's exceptions pass through."""
    import trimesh

    path = Path(path)
    try:
        return trimesh.load(str(path), force="mesh", process=False)
    except ImportError as exc:  # a Latin-1 comment, or garbage
        if "charset_normalizer" not in str(exc):
            raise
    import io

    text = path.read_bytes().decode("latin-1").encode("utf-8")
    return trimesh.load(io.BytesIO(text), file_type=path.suffix.lower()[1:], force="mesh", process=False,
                        resolver=trimesh.resolvers.FilePathResolver(str(path)))


# the fewest bytes an element can take in a file: a binary PLY property of each type
# (a text one takes 2, a digit and a separator), an OFF line
_PLY_TYPE_BYTES = {"char": 1, "uchar": 1, "int8": 1, "uint8": 1, "short": 2, "ushort": 2, "int16": 2, "uint16": 2,
                   "int": 4, "uint": 4, "int32": 4, "uint32": 4, "float": 4, "float32": 4, "double": 8, "float64": 8}
_OFF_VERTEX_BYTES, _OFF_FACE_BYTES = 6, 8   # '0 0 0\n', '3 0 1 2\n'


def _ply_min_bytes(header: list[str]) -> tuple[int, str]:
    """The fewest bytes the body of a PLY with this header can have, and what it declares."""
    binary = any(ln.split()[:2] in (["format", "binary_little_endian"], ["format", "binary_big_endian"])
                 for ln in header)
    total, declared, count, size = 0, [], 0, 0

    def flush():
        nonlocal total
        total += count * size

    for ln in header:
        tok = ln.split()
        if tok[:1] == ["element"] and len(tok) >= 3:
            flush()
            count, size = int(tok[2]), 0
            declared.append(f"{count} {tok[1]}")
        elif tok[:1] == ["property"] and len(tok) >= 3:
            if tok[1] == "list" and len(tok) >= 5:  # its count, and a face's corners: 3 at least
                corners = 3 if tok[4] in ("vertex_indices", "vertex_index") else 0
                size += (_PLY_TYPE_BYTES.get(tok[2], 1) + corners * _PLY_TYPE_BYTES.get(tok[3], 1) if binary
                         else 2 + 2 * corners)
            else:
                size += _PLY_TYPE_BYTES.get(tok[1], 1) if binary else 2
    flush()
    return total, " and ".join(declared) + " elements"


def _check_declared_counts(path: Path, suffix: str, size: int) -> None:
    """InputError when a header declares more vertices or faces than the file has room
    for (a truncated file, or a hostile count the reader would allocate first)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(65536)
    except OSError:
        return  # the reader says why
    need, declared = 0, ""
    try:
        if suffix == ".stl" and len(head) >= 84 and not head.lstrip().startswith(b"solid"):
            n = int(np.frombuffer(head[80:84], dtype="<u4")[0])
            need, declared = 84 + 50 * n, f"{n} triangles"
        elif suffix == ".ply" and head.startswith(b"ply"):
            end = head.find(b"end_header")
            if end < 0:
                return
            body, declared = _ply_min_bytes(head[:end].decode("latin-1").splitlines())
            need = end + len("end_header") + 1 + body
        elif suffix == ".off":
            words = re.sub(rb"#[^\n]*", b"", head).split()
            if words and words[0].endswith(b"OFF"):
                nv, nf = int(words[1]), int(words[2])
                need, declared = nv * _OFF_VERTEX_BYTES + nf * _OFF_FACE_BYTES, f"{nv} vertices and {nf} faces"
    except (ValueError, IndexError):
        return  # not a count: the reader names the problem
    if need > size:
        raise InputError(path, f"truncated or corrupt {suffix[1:].upper()}: the header declares {declared}, which "
                               f"take at least {need} bytes, but the file has {size}")


def _load_trimesh(path: Path, check_materials: bool = True):
    """trimesh.Trimesh from a file (scenes concatenated), or InputError."""

    if not path.exists():
        raise InputError(path, "file not found")
    if not path.is_file():
        raise InputError(path, "not a file")
    try:
        size = path.stat().st_size
        with open(path, "rb") as fh:
            fh.read(1)
    except OSError as exc:
        raise InputError(path, f"cannot read file ({exc.strerror or exc})") from None
    if size == 0:
        raise InputError(path, "file is empty")
    suffix = path.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise InputError(path, f"unsupported mesh format '{suffix}'; use one of {', '.join(MESH_SUFFIXES)}")
    _check_declared_counts(path, suffix, size)
    if suffix == ".obj" and check_materials:
        _check_obj_materials(path)
    if suffix in (".gltf", ".glb"):
        _check_gltf_files(path, check_images=check_materials)
    try:
        mesh = read_mesh_file(path)
    except Exception as exc:  # trimesh raises anything from IndexError to struct.error on garbage
        raise InputError(path, f"not a readable {suffix[1:].upper()} mesh ({exc.__class__.__name__}: {exc})") from None
    faces = getattr(mesh, "faces", None)
    if faces is None or len(faces) == 0:
        raise InputError(path, "file contains no triangles (not a mesh, or an empty scene)")
    return mesh


# --------------------------------------------------------------------------- geometry helpers


def rotation_xyz(deg) -> np.ndarray:
    """3x3 rotation: about x, then y, then z (fixed axes), angles in degrees."""
    ax, ay, az = np.radians(np.asarray(deg, dtype=np.float64))
    cx, sx, cy, sy, cz, sz = np.cos(ax), np.sin(ax), np.cos(ay), np.sin(ay), np.cos(az), np.sin(az)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


def rotation_to_up(up) -> np.ndarray:
    """(3,3) the rotation taking the unit direction `up` to +z (the shortest one;
    a half turn about x for up = -z). For the six axes: y -> rotation_xyz((90, 0, 0)),
    x -> rotation_xyz((0, -90, 0))."""
    u = np.asarray(up, dtype=np.float64)
    u = u / np.linalg.norm(u)
    z = np.array([0.0, 0.0, 1.0])
    c = float(u @ z)
    if c < -1.0 + 1e-12:
        return np.diag([1.0, -1.0, -1.0])
    k = np.cross(u, z)
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + kx + kx @ kx / (1.0 + c)


def default_up(path: str | Path) -> str:
    """The up axis a file has when --up is not given: y for glTF/GLB (Y-up by their
    specification), z for OBJ, PLY, STL and OFF."""
    return "y" if Path(path).suffix.lower() in Y_UP_SUFFIXES else "z"


def resolve_up(path: str | Path, up: str | None) -> str:
    """`up` checked (one of UP_AXES), or the file's default_up for None."""
    if up is None:
        return default_up(path)
    if up not in UP_AXES:
        raise InputError(None, f"--up must be one of {', '.join(UP_AXES)} (got '{up}')")
    return up


def up_matrix(up: str) -> np.ndarray:
    """(3,3) the exact signed permutation turning the file's axis `up` (UP_AXES) to +z:
    rotation_to_up rounded, so --up y and --rotate 90,0,0 place the same vertices."""
    return np.round(rotation_to_up(UP_AXES[up]))


def _merge_by_position(vertices: np.ndarray, faces: np.ndarray):
    """Weld vertices at the same position; returns (unique_vertices, faces, first_index).

    Positions are snapped to 1e-7 of the model size so seam copies printed with
    the same digits weld while distinct vertices never do.
    """
    extent = float(np.ptp(vertices, axis=0).max()) or 1.0
    key = np.round((vertices - vertices.min(axis=0)) / (extent * 1e-7)).astype(np.int64)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    return vertices[first], inverse[faces], first


def _used_mask(faces: np.ndarray, n: int) -> np.ndarray:
    """(n,) bool: the vertices some face uses (a mask, not np.unique's sort: big scans)."""
    mask = np.zeros(n, dtype=bool)
    mask[faces.reshape(-1)] = True
    return mask


def face_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    tri = vertices[faces]
    return 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)


def _undirected_edges(faces: np.ndarray):
    """Per face-edge (3m,) directed edges and their undirected ids.

    Returns (directed (3m,2), unique_edges (e,2), edge_id (3m,), counts (e,)).
    Face-edge j of face f is row 3f+j, from corner j to corner j+1.
    """
    directed = np.stack([faces, np.roll(faces, -1, axis=1)], axis=2).reshape(-1, 2)
    und = np.sort(directed, axis=1).astype(np.int64)
    # one int64 key per edge: np.unique on a 1-D array is several times faster than on rows (big scans)
    n = int(und.max()) + 1 if len(und) else 1
    keys, edge_id, counts = np.unique(und[:, 0] * n + und[:, 1], return_inverse=True, return_counts=True)
    unique = np.stack([keys // n, keys % n], axis=1).astype(directed.dtype)
    return directed, unique, edge_id.reshape(-1), counts


def _bbox_text(points: np.ndarray) -> str:
    lo, hi = points.min(axis=0), points.max(axis=0)
    return "x {:.1f}..{:.1f}, y {:.1f}..{:.1f}, z {:.1f}..{:.1f} mm".format(lo[0], hi[0], lo[1], hi[1], lo[2], hi[2])


def _orient_consistently(faces: np.ndarray):
    """Flip faces so that every interior edge is used in opposite directions.

    Returns (faces, ok, component_label (m,), n_components); ok is False when
    some component is non-orientable.
    Orientation is propagated along a BFS tree of the face adjacency graph; the
    flip of a face is the XOR of relative flips along its tree path, which is
    computed by pointer jumping (log-depth numpy passes instead of a face loop).
    """
    m = len(faces)
    directed, _, edge_id, counts = _undirected_edges(faces)
    face_of = np.repeat(np.arange(m), 3)
    order = np.argsort(edge_id, kind="stable")
    eid_sorted = edge_id[order]
    # pairs of face-edges sharing an undirected edge (manifold: exactly 2)
    start = np.r_[0, np.flatnonzero(np.diff(eid_sorted)) + 1]
    pair_mask = counts[eid_sorted[start]] == 2
    a = order[start[pair_mask]]
    b = order[start[pair_mask] + 1]
    fa, fb = face_of[a], face_of[b]
    # same direction on both faces -> their orientations disagree
    disagree = directed[a, 0] == directed[b, 0]
    adj = sp.coo_matrix(
        (np.r_[disagree, disagree].astype(np.int8) + 1, (np.r_[fa, fb], np.r_[fb, fa])), shape=(m, m)
    ).tocsr()
    n_comp, labels = connected_components(adj, directed=False)
    if not np.any(disagree):  # already consistent (most files): no BFS, nothing to flip
        return faces.copy(), True, labels, n_comp
    # one BFS for all components: a virtual node m links to one face of each
    roots = np.unique(labels, return_index=True)[1]
    link = sp.coo_matrix((np.ones(len(roots), np.int8), (np.full(len(roots), m), roots)), shape=(m + 1, m + 1))
    big = (sp.block_diag([adj, sp.csr_matrix((1, 1), dtype=np.int8)]) + link).tocsr()
    _, p = breadth_first_order(big, m, directed=False, return_predecessors=True)
    pred = p[:m].astype(np.int64)
    pred[(pred < 0) | (pred == m)] = -1
    # relative flip of each face to its BFS parent: data is 2 when they disagree
    rel = np.zeros(m, dtype=bool)
    has_parent = pred >= 0
    rel[has_parent] = np.asarray(adj[np.flatnonzero(has_parent), pred[has_parent]]).ravel() == 2
    flip = rel.copy()
    jump = pred.copy()
    while np.any(jump >= 0):
        sel = jump >= 0
        flip[sel] ^= flip[jump[sel]]
        nxt = np.full(m, -1, dtype=np.int64)
        nxt[sel] = jump[jump[sel]]
        jump = nxt
    faces = faces.copy()
    faces[flip] = faces[flip][:, ::-1]
    # a flipped face walks each of its edges the other way round
    start_a = np.where(flip[fa], directed[a, 1], directed[a, 0])
    start_b = np.where(flip[fb], directed[b, 1], directed[b, 0])
    ok = bool(np.all(start_a != start_b))
    return faces, ok, labels, n_comp


def _signed_volumes(vertices: np.ndarray, faces: np.ndarray, labels: np.ndarray, n_comp: int) -> np.ndarray:
    """Signed enclosed volume (mm^3) of each connected component (divergence theorem)."""
    tri = vertices[faces]
    c = tri.mean(axis=(0, 1))  # reference point near the mesh limits round-off
    tri = tri - c
    v = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])) / 6.0
    return np.bincount(labels, weights=v, minlength=n_comp)


def _cap_base_loops(path, points_2d: np.ndarray, loop_edges: list[np.ndarray], what: str = "the open base",
                    view: str = "in plan view") -> np.ndarray:
    """Triangulate the planar region bounded by the given loops, seen in 2D.

    points_2d: (n,2) every vertex projected onto the region's plane (the base: x, y).
    loop_edges: list of (k,2) vertex-index edges, one array per loop.
    what, view: how an error names the region and the projection.
    Returns (c,3) int cap faces over existing vertices (orientation arbitrary;
    fixed afterwards with the rest of the mesh). All loops are triangulated
    together and triangles kept by the even-odd rule, so nested loops (an
    annular base) give an annulus and not a filled disc.
    """
    import triangle

    edges = np.concatenate(loop_edges)
    used = np.unique(edges)
    local = np.searchsorted(used, edges)
    xy = points_2d[used]
    try:
        out = triangle.triangulate({"vertices": xy, "segments": local.astype(np.int32)}, "pYQ")
    except Exception as exc:
        raise InputError(path, f"could not cap {what} ({exc})") from None
    tris = np.asarray(out.get("triangles", np.zeros((0, 3), int)), dtype=np.int64)
    if len(out["vertices"]) != len(xy) or len(tris) == 0:
        raise InputError(path, f"could not cap {what}: its outline crosses itself {view}")
    # even-odd point-in-polygon of each triangle's centroid against all loop edges
    cen = xy[tris].mean(axis=1)
    p0, p1 = xy[local[:, 0]], xy[local[:, 1]]
    y0, y1 = p0[None, :, 1], p1[None, :, 1]
    straddle = (y0 > cen[:, None, 1]) != (y1 > cen[:, None, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = p0[None, :, 0] + (cen[:, None, 1] - y0) * (p1[None, :, 0] - p0[None, :, 0]) / (y1 - y0)
    inside = (np.count_nonzero(straddle & (x_cross > cen[:, None, 0]), axis=1) % 2) == 1
    return used[tris[inside]]


# --------------------------------------------------------------------------- main entry


class _Remarks:
    """What loading noticed: every remark in `notes`, those that are warnings (the
    user should act on them: a blank pattern ahead, data ignored) in `warnings` too."""

    def __init__(self):
        self.notes: list[str] = []
        self.warnings: list[str] = []

    def note(self, text: str) -> None:
        self.notes.append(text)

    def warn(self, text: str) -> None:
        self.notes.append(text)
        self.warnings.append(text)


def _check_arguments(path: Path, units: str, projection: str | None, rotate_deg, offset_mm,
                     work_area_mm: float) -> tuple[np.ndarray, np.ndarray]:
    """InputError on unknown units or projection, a non-finite placement or an
    unusable work area. Returns rotate_deg (3,) and offset_mm (2,) as arrays."""
    if units not in UNIT_SCALE_MM:
        raise InputError(path, f"unknown units '{units}'; allowed: {', '.join(UNIT_SCALE_MM)}")
    if projection is not None and projection not in PROJECTIONS:
        raise InputError(path, f"unknown projection '{projection}'; allowed: {', '.join(PROJECTIONS)}")
    rotate_deg = np.asarray(rotate_deg, dtype=np.float64).reshape(3)
    offset_mm = np.asarray(offset_mm, dtype=np.float64).reshape(2)
    if not (np.all(np.isfinite(rotate_deg)) and np.all(np.isfinite(offset_mm))):
        raise InputError(path, "rotation and offset must be finite numbers")
    if not (np.isfinite(work_area_mm) and work_area_mm > WORK_AREA_MARGIN_MM):
        raise InputError(path, f"work area {work_area_mm} mm is not a usable size")
    return rotate_deg, offset_mm


def _raw_arrays(path: Path, mesh) -> tuple[np.ndarray, np.ndarray]:
    """The file's vertices (n,3) float64 and faces (m,3) int64; InputError on faces
    pointing past the vertices or a used vertex that is not finite."""
    raw_v = np.asarray(mesh.vertices, dtype=np.float64)
    raw_f = np.asarray(mesh.faces, dtype=np.int64)
    if raw_f.min() < 0 or raw_f.max() >= len(raw_v):
        raise InputError(path, "faces refer to vertices that do not exist")
    bad = ~np.isfinite(raw_v).all(axis=1)
    if np.any(bad & _used_mask(raw_f, len(raw_v))):
        raise InputError(path, f"{int(np.count_nonzero(bad))} vertices have NaN or infinite coordinates")
    return raw_v, raw_f


def read_raw_mesh(path: str | Path, units: str = "mm", scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """The file's own vertices (n,3) in mm (after units and scale; not welded, placed or
    repaired) and faces (m,3), checked as load_mold checks them first: readable, faces
    in range, finite coordinates, a size a model can have. InputError otherwise, with
    load_mold's message. The materials are not read."""
    path = Path(path)
    raw_v, raw_f = _raw_arrays(path, _load_trimesh(path, check_materials=False))
    raw_v, _ = _to_mm(path, raw_v, raw_f, units, scale)
    return raw_v, raw_f


def _raw_colours(mesh, n_raw: int, remarks: _Remarks):
    """Colour sources per raw vertex (trimesh splits vertices along UV seams):
    (uv (n,2) or None, the file's texture or None, vertex colours (n,3) uint8 or None)."""
    visual = getattr(mesh, "visual", None)
    raw_uv = getattr(visual, "uv", None) if visual is not None and visual.kind == "texture" else None
    if raw_uv is not None:
        raw_uv = np.asarray(raw_uv, dtype=np.float64)
        if raw_uv.shape != (n_raw, 2) or not np.all(np.isfinite(raw_uv)):
            remarks.warn("UVs ignored: not one finite (u,v) per vertex")
            raw_uv = None
    file_tex = _material_image(visual) if raw_uv is not None else None
    raw_vc = None
    if visual is not None and visual.kind == "vertex":
        vc = np.asarray(visual.vertex_colors)
        if vc.shape[0] == n_raw and vc.shape[1] >= 3:
            raw_vc = vc[:, :3].astype(np.uint8)
    return raw_uv, file_tex, raw_vc


def _to_mm(path: Path, raw_v: np.ndarray, raw_f: np.ndarray, units: str, scale: float,
           small_ok: bool = False) -> tuple[np.ndarray, float]:
    """Vertices in mm (units, then scale) and the largest extent of the used ones;
    InputError on a bad scale or a mesh too small to be a mold (small_ok: --fit sizes it)."""
    if not (np.isfinite(scale) and scale > 0):
        raise InputError(path, f"--scale must be a positive number (got {scale})")
    with np.errstate(over="ignore", invalid="ignore"):  # (an overflow is reported below, not warned about)
        raw_v = raw_v * (UNIT_SCALE_MM[units] * float(scale))
        used_v = raw_v[_used_mask(raw_f, len(raw_v))]
        largest = float(np.ptp(used_v, axis=0).max())
    if not largest <= MAX_EXTENT_MM:
        raise InputError(path, f"largest extent is {largest:.4g} mm, too large for any model (over "
                               f"{MAX_EXTENT_MM:g} mm): wrong --units or --scale, or a corrupt coordinate")
    if largest <= 0.0:
        raise InputError(path, "all vertices coincide: the mesh has no size")
    if largest < 1.0 and not small_ok:
        hint = (f" the file looks like it is in metres: --units m makes it {largest * 1000 / UNIT_SCALE_MM[units]:.4g} "
                "mm;" if units != "m" else "")
        raise InputError(path, f"largest extent is {largest:.4g} mm, too small for a mold;{hint} or --fit scales it")
    return raw_v, largest


def _weld(path: Path, raw_v: np.ndarray, raw_f: np.ndarray, raw_uv, raw_vc, largest: float, remarks: _Remarks):
    """Weld by position, drop degenerate faces and unused vertices.
    Returns (vertices, faces, corner_uv (m,3,2) or None, vertex_colors or None, n_degenerate)."""
    vertices, faces, first = _merge_by_position(raw_v, raw_f)
    corner_uv = raw_uv[raw_f] if raw_uv is not None else None
    areas = face_areas(vertices, faces)
    degenerate = (
        (faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 0] == faces[:, 2])
        | (areas <= 1e-12 * largest * largest)
    )
    n_degenerate = int(np.count_nonzero(degenerate))
    if n_degenerate == len(faces):
        raise InputError(path, f"all {n_degenerate} faces are degenerate (zero area)")
    if n_degenerate:
        remarks.note(f"removed {n_degenerate} degenerate (zero-area) faces")
        faces = faces[~degenerate]
        if corner_uv is not None:
            corner_uv = corner_uv[~degenerate]
    used = np.flatnonzero(_used_mask(faces, len(vertices)))
    remap = np.full(len(vertices), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    vertices, faces, first = vertices[used], remap[faces], first[used]
    vertex_colors = raw_vc[first] if raw_vc is not None else None
    return vertices, faces, corner_uv, vertex_colors, n_degenerate


def _place(vertices: np.ndarray, up: str, rotate_deg: np.ndarray, offset_mm: np.ndarray) -> np.ndarray:
    """Turn axis `up` to +z, rotate about the bounding-box centre, centre the footprint at
    the offset, rest on the bed (min z = 0)."""
    if up != "z":
        vertices = vertices @ up_matrix(up).T
    if np.any(rotate_deg != 0):
        c = 0.5 * (vertices.min(axis=0) + vertices.max(axis=0))
        vertices = (vertices - c) @ rotation_xyz(rotate_deg).T + c
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    shift = np.array([-(lo[0] + hi[0]) / 2 + offset_mm[0], -(lo[1] + hi[1]) / 2 + offset_mm[1], -lo[2]])
    return vertices + shift


def fit_scale(extent_xy, offset_xy, box_xy) -> float:
    """The factor that scales a footprint of `extent_xy` (wx, wy) mm centred at `offset_xy`
    to the largest one inside the box `box_xy` (bx, by) mm centred on (0, 0); 0 when the
    offset leaves no room."""
    room = 0.5 * np.asarray(box_xy, dtype=np.float64) - np.abs(np.asarray(offset_xy, dtype=np.float64))
    ext = np.maximum(np.asarray(extent_xy, dtype=np.float64)[:2], 1e-300)
    return float(max(0.0, np.min(2.0 * room / ext)))


def scale_that_fits(scale: float, factor: float) -> str:
    """'--scale S' for the user's `scale` times a fit `factor`, S rounded down to 3 digits
    (so it does fit), or '' when nothing fits."""
    s = scale * factor
    if not s > 0:
        return ""
    digits = 10 ** (math.floor(math.log10(s)) - 2)
    return f"--scale {math.floor(s / digits * (1 + 1e-9)) * digits:.4g}"


def _fit(path: Path, vertices: np.ndarray, largest: float, fit_mm, offset_mm: np.ndarray, remarks: _Remarks):
    """--fit: `vertices` scaled about the footprint centre (on the bed) to the largest footprint
    in the box fit_mm (wx, wy) centred on the work area. Returns (vertices, largest extent)."""
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    k = fit_scale(hi - lo, offset_mm, fit_mm) * (1.0 - 1e-9)  # (round-off must not push it out again)
    if not k > 0:
        raise InputError(path, f"--fit: the offset {offset_mm[0]:g},{offset_mm[1]:g} mm leaves no room in "
                               f"{fit_mm[0]:g} x {fit_mm[1]:g} mm")
    centre = np.array([0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), 0.0])
    remarks.note(f"--fit scaled the model by {k:.4g}: largest extent {largest * k:.1f} mm, footprint "
                 f"{(hi - lo)[0] * k:.1f} x {(hi - lo)[1] * k:.1f} mm in {fit_mm[0]:g} x {fit_mm[1]:g} mm")
    return (vertices - centre) * k + centre, largest * k, k


def units_remark(extent: float, units: str, scale: float, fit: bool, remarks: _Remarks) -> str:
    """A warning (also returned, '' when none) when the file's largest extent `extent` (in its
    `units`) suggests other units: under 1 mm (probably metres) or over 2000 mm (micrometres,
    or a unit slip). Not when the user sized it with --scale (unless --fit sizes it anyway)."""
    mm = extent * UNIT_SCALE_MM[units]
    if (scale != 1.0 and not fit) or UNITS_PLAUSIBLE_MM[0] <= mm <= UNITS_PLAUSIBLE_MM[1]:
        return ""
    other = [f"--units {u} makes it {extent * f:.4g} mm" for u, f in UNIT_SCALE_MM.items()
             if u != units and UNITS_LIKELY_MM[0] <= extent * f <= UNITS_LIKELY_MM[1]]
    if mm > UNITS_PLAUSIBLE_MM[1]:
        guess = "probably micrometres or a unit slip"
        other.append(f"--scale 0.001 makes it {mm / 1000:.4g} mm")
    else:
        guess = "probably metres"
    in_mm = f" ({mm:.4g} mm)" if units != "mm" else ""
    text = (f"the file's largest extent is {extent:.4g} {units}{in_mm}: {guess}; "
            + ("; ".join(other) if other else "check --units and --scale"))
    remarks.warn(text)
    return text


def _check_work_area(path: Path, vertices: np.ndarray, work_area_mm: float, offset_mm: np.ndarray,
                     scale: float = 1.0, unit_hint: str = "") -> None:
    """InputError unless the footprint fits the work square less its margin; the message
    gives the --scale that fits (and `unit_hint`, a units_remark)."""
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    ext = hi - lo
    usable = work_area_mm - WORK_AREA_MARGIN_MM
    fits = scale_that_fits(scale, fit_scale(ext, offset_mm, (usable, usable)))
    hint = (f": {fits} fits (or --fit)" if fits else "") + (f"; {unit_hint}" if unit_hint else "")
    if max(ext[0], ext[1]) > usable:
        raise InputError(
            path,
            f"mold footprint {ext[0]:.1f} x {ext[1]:.1f} mm is larger than the work area "
            f"{work_area_mm:g} mm less a {WORK_AREA_MARGIN_MM:g} mm margin ({usable:g} mm){hint}",
        )
    half = usable / 2
    if lo[0] < -half or lo[1] < -half or hi[0] > half or hi[1] > half:
        raise InputError(
            path,
            f"mold footprint x {lo[0]:.1f}..{hi[0]:.1f}, y {lo[1]:.1f}..{hi[1]:.1f} mm leaves the work square "
            f"-{half:g}..{half:g} mm (work area {work_area_mm:g} mm, offset {offset_mm[0]:g},{offset_mm[1]:g} mm){hint}",
        )


def _check_manifold_edges(path: Path, vertices: np.ndarray, faces: np.ndarray):
    """InputError on an edge shared by more than 2 faces. Returns (unique edges (e,2), counts (e,))."""
    _, uedges, _, counts = _undirected_edges(faces)
    n_nonmanifold = int(np.count_nonzero(counts > 2))
    if n_nonmanifold:
        where = vertices[uedges[counts > 2][0]].mean(axis=0)
        raise InputError(
            path,
            f"{n_nonmanifold} non-manifold edges (shared by more than 2 faces), first near "
            f"({where[0]:.1f}, {where[1]:.1f}, {where[2]:.1f}) mm",
        )
    return uedges, counts


def _hole_loops(path: Path, vertices: np.ndarray, boundary: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """The boundary edges (k,2) split into hole loops: [(edges (j,2), their vertices' points (i,3))];
    InputError when two holes touch at a vertex."""
    nv = len(vertices)
    deg = np.bincount(boundary.ravel(), minlength=nv)
    if np.any(deg > 2):
        where = vertices[np.flatnonzero(deg > 2)[0]]
        raise InputError(
            path,
            f"holes touch each other at a vertex near ({where[0]:.1f}, {where[1]:.1f}, {where[2]:.1f}) mm; "
            "the surface must be a manifold",
        )
    return _boundary_parts(vertices, boundary)


def _boundary_parts(vertices: np.ndarray, boundary: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """The boundary edges (k,2) grouped by connection: [(edges (j,2), their vertices' points (i,3))];
    holes touching at a vertex are one part."""
    nv = len(vertices)
    g = sp.coo_matrix((np.ones(len(boundary)), (boundary[:, 0], boundary[:, 1])), shape=(nv, nv))
    _, vlabel = connected_components(g, directed=False)
    loop_of_edge = vlabel[boundary[:, 0]]
    # grouped by one sort: a noisy scan may have thousands of little holes
    order = np.argsort(loop_of_edge, kind="stable")
    starts = np.flatnonzero(np.diff(loop_of_edge[order])) + 1
    return [(e, vertices[np.unique(e)]) for e in np.split(boundary[order], starts)]


def _fill_side_holes(path: Path, vertices: np.ndarray, faces: np.ndarray, corner_uv, loops, remarks: _Remarks):
    """Fill the holes that are not on the base (a scan's missed spots), each capped flat
    across its best-fitting plane; InputError with its place for one larger than
    HOLE_MAX_AREA_FRACTION of the bounding-box diagonal squared.
    loops: [(edges (j,2), points (i,3))]. Returns (patch faces (c,3), their corner UVs (c,3,2) or None):
    each patch corner takes a UV its vertex has in the surface around the hole."""
    diag2 = float(np.sum(np.ptp(vertices, axis=0) ** 2))
    patches, too_big, filled = [], [], []
    for edges, pts in loops:
        centre = pts.mean(axis=0)
        # the plane of the rim: its two main directions (a small hole is nearly flat)
        basis = np.linalg.svd(pts - centre, full_matrices=False)[2][:2]
        where = f"centred at ({centre[0]:.1f}, {centre[1]:.1f}, {centre[2]:.1f}) mm"
        used = np.unique(edges)  # (pts are these vertices, in this order)
        patch = used[_cap_base_loops(path, (pts - centre) @ basis.T, [np.searchsorted(used, edges)],
                                     f"the hole {where}", "seen across it")]
        area = float(face_areas(vertices, patch).sum())
        rim = float(np.linalg.norm(vertices[edges[:, 0]] - vertices[edges[:, 1]], axis=1).sum())
        if area > HOLE_MAX_AREA_FRACTION * diag2:
            too_big.append(f"{where}, {area:.1f} mm² ({_bbox_text(pts)})")
            continue
        filled.append((area, f"a hole {where}: {area:.2f} mm², rim {rim:.1f} mm, {len(patch)} triangles"))
        patches.append(patch)
    flat = "its surface is flat there, not the scanned one"
    if len(filled) <= FILLED_HOLES_LISTED:
        for _, text in filled:
            remarks.warn(f"filled {text}; {flat}")
    elif filled:  # a noisy scan's thousand pinholes: one warning, not a thousand
        largest = max(filled)
        remarks.warn(f"filled {len(filled)} holes, {sum(a for a, _ in filled):.1f} mm² in all, the largest "
                     f"{largest[1]}; their surface is flat there, not the scanned one")
    if too_big:
        raise InputError(path, f"mesh is not closed: {len(too_big)} hole(s) not on the base too large to fill "
                               f"(over {100 * HOLE_MAX_AREA_FRACTION:g} % of the bounding-box diagonal squared, "
                               f"{HOLE_MAX_AREA_FRACTION * diag2:.0f} mm²): " + "; ".join(too_big[:3]))
    patch = np.concatenate(patches) if patches else np.zeros((0, 3), np.int64)
    if corner_uv is None:
        return patch, None
    uv_of_vertex = np.zeros((len(vertices), 2))
    uv_of_vertex[faces.ravel()] = corner_uv.reshape(-1, 2)
    return patch, uv_of_vertex[patch]


def _close_base(path: Path, vertices: np.ndarray, faces: np.ndarray, corner_uv, uedges: np.ndarray,
                counts: np.ndarray, remarks: _Remarks):
    """Close the surface: cap an open base (holes within BASE_TOLERANCE_MM of the bed)
    and fill small holes elsewhere (_fill_side_holes).
    Returns (faces, capped (m,) bool: the base's cap, corner_uv, base loops capped, unique edges)."""
    capped = np.zeros(len(faces), dtype=bool)
    boundary = uedges[counts == 1]
    if not len(boundary):
        return faces, capped, corner_uv, 0, uedges
    loops = _hole_loops(path, vertices, boundary)
    zmin = vertices[:, 2].min()
    on_base = [np.all(pts[:, 2] - zmin <= BASE_TOLERANCE_MM) for _, pts in loops]
    base = [e for (e, _), b in zip(loops, on_base) if b]
    patch, patch_uv = _fill_side_holes(path, vertices, faces, corner_uv, [lp for lp, b in zip(loops, on_base)
                                                                          if not b], remarks)
    cap = _cap_base_loops(path, vertices[:, :2], base) if base else np.zeros((0, 3), np.int64)
    if base:
        remarks.note(f"capped {len(base)} open base loop(s) with {len(cap)} triangles")
    faces = np.concatenate([faces, patch, cap])
    capped = np.r_[capped, np.zeros(len(patch), dtype=bool), np.ones(len(cap), dtype=bool)]
    if corner_uv is not None:
        corner_uv = np.concatenate([corner_uv, patch_uv, np.zeros((len(cap), 3, 2))])
    _, uedges, _, counts = _undirected_edges(faces)
    if np.any(counts != 2):
        raise InputError(path, "could not cap the open base into a closed surface (base outline overlaps the mold)")
    return faces, capped, corner_uv, len(base), uedges


def _cut_ragged_base(path: Path, setting: str, mesh: tuple, largest: float, offset_mm: np.ndarray,
                     remarks: _Remarks) -> tuple:
    """Cut an open, ragged base flat (sim/base_cut.py) and place the rest back on the bed.
    mesh: (vertices, faces, corner_uv or None, vertex_colors or None, unique edges, edge counts).
    Returns (mesh so, changed only when cut; the height cut off in mm, or None)."""
    vertices, faces, corner_uv, vertex_colors, uedges, counts = mesh
    zmin = vertices[:, 2].min()
    height = float(vertices[:, 2].max() - zmin)
    boundary = uedges[counts == 1]
    # (a scan's ragged rim may pinch at a vertex: it is cut away, so it is no reason to refuse)
    rims = [pts[:, 2] - zmin for _, pts in _boundary_parts(vertices, boundary)] if len(boundary) else []
    setting = base_cut.parse_base_cut(setting)
    spans = [(float(z.min()), float(z.max())) for z in rims]
    if setting in (base_cut.BASE_CUT_AUTO, base_cut.BASE_CUT_OFF):
        # an open base: a rim coming down to the lowest point (cut_height refuses one rising past the band)
        rim_top = max([hi for lo, hi in spans if lo <= BASE_TOLERANCE_MM], default=None)
        while rim_top is not None:  # a hole the cut would open into the base joins it
            reach = max(hi for lo, hi in spans if lo < rim_top + base_cut.BASE_CUT_MARGIN_MM)
            if reach <= rim_top:
                break
            rim_top = reach
    else:  # every hole the given cut reaches into
        rim_top = max([hi for lo, hi in spans if lo < float(setting)], default=None)
    if rim_top is not None and rim_top <= BASE_TOLERANCE_MM and setting == base_cut.BASE_CUT_AUTO:
        rim_top = None  # flat enough: capped as it is
    if rim_top is not None and setting == base_cut.BASE_CUT_OFF:
        raise InputError(path, f"the open base is not flat: its rim reaches {rim_top:.2f} mm above the lowest point "
                               f"(--base-cut off; only a base within {BASE_TOLERANCE_MM:g} mm of the bed is capped "
                               "as it is)")
    z_cut = base_cut.cut_height(path, setting, rim_top, height)
    if z_cut is None:
        return mesh, None
    m = len(faces)
    parts = [np.zeros((m, 3, 0))]
    if corner_uv is not None:
        parts.append(corner_uv)
    if vertex_colors is not None:
        parts.append(vertex_colors[faces].astype(np.float64))
    corners, attrs = base_cut.clip_above(vertices[faces], np.concatenate(parts, axis=2), zmin + z_cut)
    k = len(corners)
    raw_uv = attrs[:, :, :2].reshape(-1, 2) if corner_uv is not None else None
    raw_vc = (np.clip(np.rint(attrs[:, :, -3:]), 0, 255).astype(np.uint8).reshape(-1, 3)
              if vertex_colors is not None else None)
    vertices, faces, corner_uv, vertex_colors, _ = _weld(path, corners.reshape(-1, 3), np.arange(3 * k).reshape(k, 3),
                                                         raw_uv, raw_vc, largest, remarks)
    vertices = _place(vertices, "z", np.zeros(3), offset_mm)
    uedges, counts = _check_manifold_edges(path, vertices, faces)
    what = f"its rim reached {rim_top:.2f} mm" if rim_top is not None else "it had no holes"
    remarks.warn(f"open base cut flat {z_cut:.2f} mm above the lowest point ({what}) and capped: the model is "
                 f"{z_cut:.2f} mm shorter; --base-cut MM sets the height, --base-cut off refuses instead")
    return (vertices, faces, corner_uv, vertex_colors, uedges, counts), z_cut


def _orient_outward(path: Path, vertices: np.ndarray, faces: np.ndarray, corner_uv, largest: float):
    """Consistent orientation, then outward per component; InputError when not
    orientable or enclosing no volume. Returns (faces, corner_uv, components)."""
    faces_o, ok, labels, n_comp = _orient_consistently(faces)
    if not ok:
        raise InputError(path, "surface is not orientable (inside and outside cannot be told apart)")
    flipped = np.any(faces_o != faces, axis=1)
    faces = faces_o
    vol = _signed_volumes(vertices, faces, labels, n_comp)
    neg = vol[labels] < 0
    faces[neg] = faces[neg][:, ::-1]
    flipped ^= neg
    if corner_uv is not None:
        corner_uv[flipped] = corner_uv[flipped][:, ::-1]
    if np.any(np.abs(vol) <= 1e-9 * largest**3):
        raise InputError(path, "mold encloses no volume (flat or zero-thickness surface)")
    return faces, corner_uv, n_comp


def crossing_edges(vertices: np.ndarray, faces: np.ndarray, edges: np.ndarray) -> int:
    """How many of the mesh's `edges` (e,2) pass through one of its faces: 0 for a surface
    that does not cross itself. Two triangles that cross have an edge of one through the
    other, so each edge is cast as a segment both ways (the core's BVH); a hit on a face
    that shares one of the edge's vertices is where they meet, not a crossing."""
    if not len(edges):
        return 0
    bvh = _core.MeshBVH(np.ascontiguousarray(vertices, dtype=np.float64), np.ascontiguousarray(faces, dtype=np.int32))
    crossing = np.zeros(len(edges), dtype=bool)
    eps = 1e-6  # of the edge's length: its own end faces lie at 0 and 1
    for a, b in ((0, 1), (1, 0)):
        o = np.ascontiguousarray(vertices[edges[:, a]], dtype=np.float64)
        d = np.ascontiguousarray(vertices[edges[:, b]] - o)
        # (t_max: only the edge itself is cast, which keeps a big scan's check to seconds)
        t, f = (np.asarray(x) for x in bvh.first_ray_hits(o, d, eps, 1 - eps))
        hit = (f >= 0) & (t < 1 - eps)
        fv = faces[np.where(hit, f, 0)]
        touches = (fv == edges[:, :1]).any(axis=1) | (fv == edges[:, 1:]).any(axis=1)
        crossing |= hit & ~touches
    return int(np.count_nonzero(crossing))


def _warn_self_intersections(vertices: np.ndarray, faces: np.ndarray, uedges: np.ndarray, remarks: _Remarks) -> None:
    n = crossing_edges(vertices, faces, uedges)
    if n:
        remarks.warn(f"the surface crosses itself ({n} edges pass through other faces): inside and outside are "
                     "ambiguous there, so contact, distances and landing points near it are unreliable; repair "
                     "the mesh")


def _colour_source(projection: str | None, corner_uv, tex_override, file_tex, vertex_colors, remarks: _Remarks):
    """UVs+texture, else vertex colours, else a top projection of a given texture;
    none of them is fine (blank pattern), not an error.
    Returns (texture or None, projection or None, colour_source, vertex_colors)."""
    tex = tex_override if tex_override is not None else file_tex
    proj = None
    if projection == "top" or (corner_uv is None and tex_override is not None):
        if tex is None:
            source_kind = "none"
            remarks.warn("projection 'top' needs a texture (--texture): the pattern will be blank")
        else:
            proj, source_kind = "top", "top-projection"
            remarks.note(
                "texture projected from the top over the mold's xy bounding box"
                + (" (mesh UVs ignored)" if corner_uv is not None else " (mesh has no UVs)")
            )
    elif corner_uv is not None and tex is not None:
        source_kind = "uv-texture"
    elif vertex_colors is not None:
        source_kind, tex = "vertex-colors", None
    else:
        source_kind = "none"
        if corner_uv is not None:
            remarks.warn("mesh has UVs but no texture: the pattern will be blank")
    return tex, proj, source_kind, vertex_colors


def _simplified_closed(full: MoldMesh, target: int, largest: float):
    """The full surface simplified to about `target` triangles, oriented outward:
    (vertices, faces) or None when the collapse left it open, non-manifold, flat or of
    another genus (a pinched high-valence vertex): the physics then keeps the full one."""
    v, f = physics_mesh.simplified_surface(full.vertices, full.faces, target)
    if not len(f):
        return None
    used = np.flatnonzero(_used_mask(f, len(v)))
    remap = np.full(len(v), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    v, f = v[used], remap[f]
    _, uedges, _, counts = _undirected_edges(f)
    if np.any(counts != 2):
        return None
    f, ok, labels, n_comp = _orient_consistently(f)
    vol = _signed_volumes(v, f, labels, n_comp)
    if not ok or np.any(np.abs(vol) <= 1e-9 * largest**3):
        return None
    f[vol[labels] < 0] = f[vol[labels] < 0][:, ::-1]
    genus = int(round((2 * n_comp - (len(v) - len(uedges) + len(f))) / 2))
    return (v, f) if genus == full.genus else None


def _for_physics(full: MoldMesh, step_mm: float | None, largest: float, remarks: _Remarks) -> MoldMesh:
    """The mold the physics runs on: `full` itself unless it is much finer than a
    surface sampled every `step_mm` needs (physics_mesh.target_triangles), then its
    simplification, which keeps `full` for colour lookups (MoldMesh.full). The reason
    goes into physics_reason and the notes."""
    n = len(full.faces)
    if step_mm is None:
        full.physics_reason = "full mesh used: simplification is off (--no-simplify)"
        return full
    area = float(np.sum(face_areas(full.vertices, full.faces)))
    target = physics_mesh.target_triangles(area, step_mm)
    edge = physics_mesh.EDGE_PER_STEP * step_mm
    if not physics_mesh.needs_simplifying(n, target):
        full.physics_reason = (f"full mesh used: {n} triangles are within {physics_mesh.SIMPLIFY_ABOVE:g} x the {target} "
                               f"that {edge:g} mm edges give over its {area:.0f} mm² (half the physics' {step_mm:g} "
                               "mm step)")
        return full
    simple = _simplified_closed(full, target, largest)
    if simple is None:
        full.physics_reason = f"full mesh used: simplifying {n} triangles to {target} did not keep it closed"
        remarks.warn(full.physics_reason + " and manifold; the physics runs on all of them (slower)")
        return full
    v, f = simple
    _, face, bary = closest_on(full, face_centroids(v, f))
    reason = (f"simplified from {n} to {len(f)} triangles for the physics: edges of about {edge:g} mm (half its "
              f"{step_mm:g} mm step) over {area:.0f} mm²; colour is looked up on the full mesh")
    remarks.note(reason)
    vc = None
    if full.vertex_colors is not None:
        _, vface, vbary = closest_on(full, v)
        rgb, _ = mold_colors_at(full, vface, vbary, v)
        vc = np.clip(np.round(rgb * 255), 0, 255).astype(np.uint8)
    return dataclass_replace(full, vertices=np.ascontiguousarray(v), faces=np.ascontiguousarray(f, dtype=np.int32),
                             corner_uv=None, vertex_colors=vc, capped_faces=full.capped_faces[face.astype(np.int64)],
                             physics_reason=reason, full=full, own_bvh=None)


def face_centroids(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(m,3) the centroids of the faces, mm."""
    return np.ascontiguousarray(vertices[faces].mean(axis=1))


def closest_on(mold: MoldMesh, points: np.ndarray):
    """Closest points on `mold`'s own triangles (its tree built once, kept across move_mold)
    for points (k,3) mm. Returns (distance (k,) mm, face (k,) int64, bary (k,3))."""
    if mold.own_bvh is None:
        mold.own_bvh = (_core.MeshBVH(np.ascontiguousarray(mold.vertices, dtype=np.float64),
                                      np.ascontiguousarray(mold.faces, dtype=np.int32)), np.zeros(3))
    bvh, moved = mold.own_bvh
    d, f, b, _ = (np.asarray(a) for a in bvh.closest_points(np.ascontiguousarray(points - moved, dtype=np.float64)))
    return d, f.astype(np.int64), b


def load_mold(
    path: str | Path,
    texture: str | Path | None = None,
    projection: str | None = None,
    units: str = "mm",
    scale: float = 1.0,
    rotate_deg=(0.0, 0.0, 0.0),
    offset_mm=(0.0, 0.0),
    work_area_mm: float = 110.0,
    up: str | None = None,
    base_cut_setting: str = base_cut.BASE_CUT_AUTO,
    physics_step_mm: float | None = None,
    fit_mm: tuple[float, float] | None = None,
) -> MoldMesh:
    """Read, validate, place and close a mold mesh.

    path          OBJ, PLY, STL, OFF, GLB/GLTF (scenes are concatenated)
    texture       image file overriding the file's own texture; used with the
                  mesh's UVs, or projected from the top when there are none
    projection    None or 'top' (planar projection of `texture` over the xy
                  bounding box; default when a texture comes without UVs)
    units         unit of the file's coordinates: 'mm', 'cm', 'm' or 'in'
    scale         extra uniform scale applied after the unit conversion
    rotate_deg    (rx, ry, rz) degrees, applied about x, then y, then z, around
                  the bounding-box centre
    offset_mm     (dx, dy) of the footprint centre from the work-area centre
    work_area_mm  side of the machine's square work area
    up            the file's axis that becomes +z ('z', '-z', 'y', '-y', 'x', '-x'),
                  turned before rotate_deg; None: the file's convention (default_up)
    base_cut_setting  an open, ragged base: 'auto', 'off' or a height in mm (sim/base_cut.py)
    physics_step_mm  the step the physics samples the surface at (SDF voxel, film contour
                  edge): a mesh far finer is simplified for the physics (physics_mesh),
                  the full one kept for colour (MoldMesh.full); None: never simplified
    fit_mm        (wx, wy) mm: scale the model (after units and scale) to the largest
                  footprint inside this box centred on the work-area centre (--fit); None: not
    Returns a MoldMesh (mm, z up, min z = 0). Raises InputError on bad input.
    """
    path = Path(path)
    rotate_deg, offset_mm = _check_arguments(path, units, projection, rotate_deg, offset_mm, work_area_mm)
    up = resolve_up(path, up)
    # the texture override is checked first: a missing texture is the user's typo,
    # cheaper to report than anything about the mesh
    tex_override = read_texture(texture) if texture is not None else None
    # (with a texture given, the file's own material is not used: no need for it to be there)
    mesh = _load_trimesh(path, check_materials=tex_override is None)
    remarks = _Remarks()
    raw_v, raw_f = _raw_arrays(path, mesh)
    raw_uv, file_tex, raw_vc = _raw_colours(mesh, len(raw_v), remarks)
    raw_v, largest = _to_mm(path, raw_v, raw_f, units, scale, small_ok=fit_mm is not None)
    unit_hint = units_remark(largest / scale / UNIT_SCALE_MM[units], units, scale, fit_mm is not None, remarks)
    vertices, faces, corner_uv, vertex_colors, n_degenerate = _weld(path, raw_v, raw_f, raw_uv, raw_vc, largest,
                                                                    remarks)
    placed = _place(vertices, up, rotate_deg, offset_mm)
    if fit_mm is not None:
        placed, largest, k = _fit(path, placed, largest, fit_mm, offset_mm, remarks)
        vertices = vertices * k  # (_place is scale-equivariant: the upright copy below is sized the same)
    # (the work area is checked before topology: cheaper, and clearer first)
    _check_work_area(path, placed, work_area_mm, offset_mm, scale, unit_hint)
    # the base is cut and closed standing upright (after --up, before the finer tilt): a
    # scan's base is its bottom as it stands, and a tilted dip keeps the same surface
    upright = _place(vertices, up, np.zeros(3), offset_mm)
    uedges, counts = _check_manifold_edges(path, upright, faces)
    (upright, faces, corner_uv, vertex_colors, uedges, counts), cut_mm = _cut_ragged_base(
        path, base_cut_setting, (upright, faces, corner_uv, vertex_colors, uedges, counts), largest, offset_mm,
        remarks)
    faces, capped, corner_uv, n_base, uedges = _close_base(path, upright, faces, corner_uv, uedges, counts, remarks)
    # (uncut, the file's vertices are placed in one go, as before: not a round-off apart)
    vertices = placed if cut_mm is None else _place(upright, "z", rotate_deg, offset_mm)
    faces, corner_uv, n_comp = _orient_outward(path, vertices, faces, corner_uv, largest)
    chi = len(vertices) - len(uedges) + len(faces)
    genus = int(round((2 * n_comp - chi) / 2))
    tex, proj, source_kind, vertex_colors = _colour_source(projection, corner_uv, tex_override, file_tex,
                                                           vertex_colors, remarks)
    mold = MoldMesh(
        vertices=np.ascontiguousarray(vertices, dtype=np.float64),
        faces=np.ascontiguousarray(faces, dtype=np.int32),
        corner_uv=None if corner_uv is None else np.ascontiguousarray(corner_uv, dtype=np.float64),
        texture=tex,
        vertex_colors=vertex_colors,
        projection=proj,
        source=str(path),
        open_base_loops=n_base,
        capped_faces=capped,
        genus=genus,
        units=units,
        up=up,
        degenerate_faces_removed=n_degenerate,
        base_cut_mm=cut_mm,
        colour_source=source_kind,
        notes=remarks.notes,
        warnings=remarks.warnings,
        triangles_in=len(faces),
    )
    mold = _for_physics(mold, physics_step_mm, largest, remarks)
    _warn_self_intersections(mold.vertices, mold.faces, uedges if mold.full is None else
                             _undirected_edges(mold.faces)[1], remarks)
    return mold


# --------------------------------------------------------------------------- colour lookup


def sample_bilinear(image: np.ndarray, u: np.ndarray, v: np.ndarray, wrap: bool = True) -> np.ndarray:
    """Bilinear texture lookup.

    image (H,W,C) uint8; u, v (k,) texture coordinates, v = 1 at image row 0.
    wrap: repeat the texture outside [0,1] (UV maps) or clamp to the edge.
    Returns (k,C) float64 in [0,1]. Pixel centres sit at ((i+0.5)/W, 1-(j+0.5)/H).
    """
    h, w = image.shape[:2]
    x = np.asarray(u, dtype=np.float64) * w - 0.5
    y = (1.0 - np.asarray(v, dtype=np.float64)) * h - 0.5
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    x0, y0 = x0.astype(np.int64), y0.astype(np.int64)
    x1, y1 = x0 + 1, y0 + 1
    if wrap:
        x0, x1, y0, y1 = x0 % w, x1 % w, y0 % h, y1 % h
    else:
        x0, x1 = np.clip(x0, 0, w - 1), np.clip(x1, 0, w - 1)
        y0, y1 = np.clip(y0, 0, h - 1), np.clip(y1, 0, h - 1)
    img = image.reshape(h, w, -1).astype(np.float64) / 255.0
    top = img[y0, x0] * (1 - fx) + img[y0, x1] * fx
    bot = img[y1, x0] * (1 - fx) + img[y1, x1] * fx
    return top * (1 - fy) + bot * fy


def move_mold(mold: MoldMesh, shift_mm) -> None:
    """Translate `mold` by shift_mm (3,) in place, with the full-resolution mesh its colour
    comes from (MoldMesh.full): the two must stay on top of each other."""
    shift = np.asarray(shift_mm, dtype=np.float64).reshape(3)
    mold.vertices = mold.vertices + shift
    if mold.full is not None:
        move_mold(mold.full, shift)
    if mold.own_bvh is not None:
        mold.own_bvh = (mold.own_bvh[0], mold.own_bvh[1] + shift)


def full_resolution_site(mold: MoldMesh, face: np.ndarray, bary: np.ndarray, points: np.ndarray):
    """Where surface points of `mold` lie on the mesh their colour comes from: on
    mold.full (the closest point there) when `mold` was simplified for the physics,
    else where they are. face (k,), bary (k,3), points (k,3) mm.
    Returns (the MoldMesh to look colours up on, face (k,) int64, bary (k,3))."""
    if mold.full is None or not len(face):
        return mold, face, bary
    _, f, b = closest_on(mold.full, np.asarray(points, dtype=np.float64))
    return mold.full, f, b


def mold_colors_at(mold: MoldMesh, face: np.ndarray, bary: np.ndarray, points: np.ndarray):
    """Mold colour at surface points given by a closest-point query.

    face   (k,) int face ids into mold.faces
    bary   (k,3) barycentric coordinates in that face (corner order of mold.faces)
    points (k,3) mm, the points themselves (used by the 'top' projection)
    Returns rgb (k,3) float64 in [0,1] and has_colour (k,) bool. Base caps and
    molds without any colour source give has_colour False (and rgb 0).
    """
    face = np.asarray(face, dtype=np.int64).reshape(-1)
    k = len(face)
    bary = np.asarray(bary, dtype=np.float64).reshape(k, 3)
    points = np.asarray(points, dtype=np.float64).reshape(k, 3)
    if k and (face.min() < 0 or face.max() >= len(mold.faces)):
        raise ValueError("face index out of range")
    mold, face, bary = full_resolution_site(mold, face, bary, points)
    rgb = np.zeros((k, 3), dtype=np.float64)
    has = ~mold.capped_faces[face]
    if mold.projection == "top" and mold.texture is not None:
        lo, hi = mold.vertices[:, :2].min(axis=0), mold.vertices[:, :2].max(axis=0)
        span = np.where(hi > lo, hi - lo, 1.0)
        uv = (points[:, :2] - lo) / span
        # clamp: a projection has no meaningful repeat beyond the footprint
        rgb = sample_bilinear(mold.texture, uv[:, 0], uv[:, 1], wrap=False)
    elif mold.corner_uv is not None and mold.texture is not None:
        uv = np.einsum("kc,kcd->kd", bary, mold.corner_uv[face])
        rgb = sample_bilinear(mold.texture, uv[:, 0], uv[:, 1], wrap=True)
    elif mold.vertex_colors is not None:
        vc = mold.vertex_colors.astype(np.float64) / 255.0
        rgb = np.einsum("kc,kcd->kd", bary, vc[mold.faces[face]])
    else:
        has = np.zeros(k, dtype=bool)
    rgb = np.clip(rgb, 0.0, 1.0)
    rgb[~has] = 0.0
    return rgb, has
