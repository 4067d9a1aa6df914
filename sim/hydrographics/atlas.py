"""The atlas: one image of a model coloured per vertex, seen from four sides,
with a title and a colour legend. Multi-immersion draws its segmentation with it
(segmentation.png), the direction search its unreachable surface (unreachable.png).
"""
from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from fabsim.sim.preview import render_mesh_preview


def write_atlas(path, vertices: np.ndarray, faces: np.ndarray, colours: np.ndarray, title_lines: list[str],
                legend: list[tuple]) -> None:
    """A PNG at `path`: four views of the model (turned 0/90/180/270° about z),
    400x300 px each, tiled 2x2 under a band of `title_lines` and a `legend`.

    vertices (V,3) mm, faces (F,3), colours (V,3) in [0,1] per vertex; legend:
    (colour (3,) in [0,1], label) pairs drawn as swatches in one row.
    Raises what VTK raises without an OpenGL context (callers warn and go on).
    """
    c0 = 0.5 * (vertices.min(axis=0) + vertices.max(axis=0))
    tiles = []
    with tempfile.TemporaryDirectory() as tmp:
        views = [(0, 0), (90, 0), (180, 0), (270, 0)]
        for n, (az, flip) in enumerate(views):
            a = math.radians(az)
            r = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1.0]])
            v = (vertices - c0) @ r.T
            p = Path(tmp) / f"v{n}.png"
            render_mesh_preview(p, v, faces, colours, size=(400, 300))
            with Image.open(p) as im:
                tiles.append(im.convert("RGB").copy())
    w, h = tiles[0].size
    band = 18 * (len(title_lines) + 1)
    out = Image.new("RGB", (2 * w, 2 * h + band), "white")
    for n, t in enumerate(tiles):
        out.paste(t, ((n % 2) * w, (n // 2) * h + band))
    d = ImageDraw.Draw(out)
    for n, line in enumerate(title_lines):
        d.text((6, 3 + 18 * n), line, fill=(0, 0, 0))
    x = 6
    for colour, label in legend:
        d.rectangle([x, band - 15, x + 12, band - 3], fill=tuple(int(255 * c) for c in colour))
        d.text((x + 16, band - 16), label, fill=(0, 0, 0))
        x += 16 + 7 * len(label) + 14
    out.save(str(path), format="PNG")
