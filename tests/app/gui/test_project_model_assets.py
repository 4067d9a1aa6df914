"""A project carries the files its model needs (app/project.model_assets): the
files the mesh reader actually opens (sim/mold_io.reader_path), not the paths
as the model writes them. A texture an .mtl names by a path that is not there,
found by its bare file name next to the model, was left out of the project, so
the saved project reopened with "texture file not found" once the original was
gone; a .gltf's buffer and image files were never copied."""
from __future__ import annotations

import json
import shutil
import zipfile

import numpy as np
import pytest

from fabsim.app.workbench.project import Project, model_assets

_V = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)]
_F = [(0, 2, 1), (0, 3, 2), (4, 5, 6), (4, 6, 7), (0, 1, 5), (0, 5, 4),
      (3, 7, 6), (3, 6, 2), (0, 4, 7), (0, 7, 3), (1, 2, 6), (1, 6, 5)]


def _texture(path):
    from PIL import Image

    img = np.zeros((8, 8, 3), np.uint8)
    img[:, :4] = (200, 30, 30)  # two colours: a texture, not a flat fill
    img[:, 4:] = (30, 30, 200)
    Image.fromarray(img).save(path)


def _painted_cube(folder, map_kd: str):
    """A 20 mm cube with UVs whose .mtl names its texture as `map_kd`; the texture
    itself is painted.png next to the model."""
    folder.mkdir(parents=True)
    lines = ["mtllib painted.mtl", "usemtl paint"]
    lines += [f"v {20 * (x - 0.5)} {20 * (y - 0.5)} {20 * z}" for x, y, z in _V]
    lines += [f"vt {x % 1.0} {y % 1.0}" for x, y, _ in _V]
    lines += ["f " + " ".join(f"{i + 1}/{i + 1}" for i in f) for f in _F]
    (folder / "painted.obj").write_text("\n".join(lines) + "\n")
    (folder / "painted.mtl").write_text(f"newmtl paint\nKd 1 1 1\nmap_Kd {map_kd}\n")
    _texture(folder / "painted.png")
    return folder / "painted.obj"


def _save_move_reopen(model, tmp_path):
    p = Project()
    p.load_model(str(model))
    assert p.mold.colour_source == "uv-texture"
    texture_before = p.mold.texture.copy()
    saved = p.save(tmp_path / "saved.fabsim")
    shutil.move(str(model.parent), str(tmp_path / "moved_away"))  # the original is gone
    q = Project()
    q.open(saved)
    assert q.mold is not None and q.mold.colour_source == "uv-texture"
    assert np.array_equal(q.mold.texture, texture_before)
    with zipfile.ZipFile(saved) as z:
        return sorted(n for n in z.namelist() if n.startswith("assets/model/"))


@pytest.mark.parametrize("map_kd", ["textures/painted.png", "/elsewhere/on/disk/painted.png",
                                    "C:/Users/someone/painted.png"])
def test_texture_found_by_its_bare_name_is_saved(map_kd, tmp_path):
    model = _painted_cube(tmp_path / "orig", map_kd)
    assert model_assets(model)[-1] == (tmp_path / "orig" / "painted.png")
    names = _save_move_reopen(model, tmp_path)
    assert names == ["assets/model/painted.mtl", "assets/model/painted.obj", "assets/model/painted.png"]


def test_texture_in_a_subfolder_keeps_its_place(tmp_path):
    model = _painted_cube(tmp_path / "orig", "maps/painted.png")
    (tmp_path / "orig" / "maps").mkdir()
    (tmp_path / "orig" / "painted.png").rename(tmp_path / "orig" / "maps" / "painted.png")
    names = _save_move_reopen(model, tmp_path)
    assert "assets/model/maps/painted.png" in names


def test_gltf_buffers_and_images_are_saved(tmp_path):
    """A .gltf reads its geometry from a buffer file and its texture from an image file."""
    folder = tmp_path / "orig"
    folder.mkdir()
    pos = np.asarray([(20 * (x - 0.5), 20 * (y - 0.5), 20 * z) for x, y, z in _V], np.float32)
    uv = (pos[:, :2] / 20.0 + 0.5).astype(np.float32)
    idx = np.asarray(_F, np.uint32).ravel()
    blob = pos.tobytes() + uv.tobytes() + idx.tobytes()
    (folder / "bin").mkdir()
    (folder / "bin" / "cube.bin").write_bytes(blob)
    _texture(folder / "skin.png")
    views = [(0, pos.nbytes), (pos.nbytes, uv.nbytes), (pos.nbytes + uv.nbytes, idx.nbytes)]
    g = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
         "buffers": [{"uri": "bin/cube.bin", "byteLength": len(blob)}],
         "bufferViews": [{"buffer": 0, "byteOffset": o, "byteLength": n} for o, n in views],
         "accessors": [{"bufferView": 0, "componentType": 5126, "count": 8, "type": "VEC3",
                        "min": pos.min(0).tolist(), "max": pos.max(0).tolist()},
                       {"bufferView": 1, "componentType": 5126, "count": 8, "type": "VEC2"},
                       {"bufferView": 2, "componentType": 5125, "count": len(idx), "type": "SCALAR"}],
         "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1}, "indices": 2,
                                     "material": 0}]}],
         "images": [{"uri": "skin.png"}], "textures": [{"source": 0}],
         "materials": [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]}
    (folder / "cube.gltf").write_text(json.dumps(g))
    names = _save_move_reopen(folder / "cube.gltf", tmp_path)
    assert names == ["assets/model/bin/cube.bin", "assets/model/cube.gltf", "assets/model/skin.png"]
