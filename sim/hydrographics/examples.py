"""The thesis' hydrographics accuracy set-ups (§3.6.1.3, Fig 3.15) as files:

    python -m fabsim.sim.hydrographics.examples DIR

writes into DIR
  latlong.png          latitude/longitude lines every 15° on an equirectangular
                       image (for the bundled UV sphere, earth_sphere.obj)
  plate_120x120x10.obj + plate_grid.png
                       the 120 x 120 x 10 mm plate with UVs on its big faces
                       (a 10 mm grid) and thin strips on its sides

then the README's `fabsim hydrograph` commands run the plate dipped at 30° and
the Ø80 mm sphere north pole first with those textures.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np


def latlong_texture(width: int = 1440, step_deg: float = 15.0, line_px: int = 3) -> np.ndarray:
    """(H,W,3) uint8 equirectangular image: black lines every step_deg on white,
    the equator red, meridian 0 blue."""
    h = width // 2
    img = np.full((h, width, 3), 255, dtype=np.uint8)
    lon = (np.arange(width) + 0.5) / width * 360.0 - 180.0
    lat = 90.0 - (np.arange(h) + 0.5) / h * 180.0
    half = 0.5 * line_px * 360.0 / width
    on_lon = np.abs((lon + 180.0 + half) % step_deg - half) <= half
    on_lat = np.abs((lat + 90.0 + half) % step_deg - half) <= half
    img[:, on_lon] = 0
    img[on_lat, :] = 0
    img[np.abs(lat) <= half, :] = (220, 0, 0)
    img[:, np.abs(lon) <= half] = (0, 0, 220)
    return img


def grid_texture(size: int = 1200, cells: int = 12, line_px: int = 4) -> np.ndarray:
    """(size,size,3) uint8: a cells x cells grid of black lines on white."""
    img = np.full((size, size, 3), 255, dtype=np.uint8)
    for k in range(cells + 1):
        p = min(size - line_px, int(round(k * size / cells)))
        img[p:p + line_px, :] = 0
        img[:, p:p + line_px] = 0
    return img


def write_plate_obj(path: Path, texture_name: str, size=(120.0, 120.0, 10.0)) -> None:
    """A closed box with per-face UVs: the two big faces map the whole texture
    (the grid's 12 cells are 10 mm), the sides a thin strip of it."""
    sx, sy, sz = (0.5 * s for s in size)
    # 6 faces, 4 corners each (counter-clockwise seen from outside)
    quads = [
        ([(-sx, -sy, sz), (sx, -sy, sz), (sx, sy, sz), (-sx, sy, sz)], "top"),
        ([(-sx, sy, -sz), (sx, sy, -sz), (sx, -sy, -sz), (-sx, -sy, -sz)], "bottom"),
        ([(-sx, -sy, -sz), (sx, -sy, -sz), (sx, -sy, sz), (-sx, -sy, sz)], "side"),
        ([(sx, sy, -sz), (-sx, sy, -sz), (-sx, sy, sz), (sx, sy, sz)], "side"),
        ([(sx, -sy, -sz), (sx, sy, -sz), (sx, sy, sz), (sx, -sy, sz)], "side"),
        ([(-sx, sy, -sz), (-sx, -sy, -sz), (-sx, -sy, sz), (-sx, sy, sz)], "side"),
    ]
    lines = [f"mtllib {path.with_suffix('.mtl').name}", "usemtl grid"]
    vt = []
    nv = 0
    for corners, kind in quads:
        for c in corners:
            lines.append("v {:g} {:g} {:g}".format(*c))
        if kind == "side":
            uv = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0 / 12), (0.0, 1.0 / 12)]
        elif kind == "top":
            uv = [((c[0] + sx) / (2 * sx), (c[1] + sy) / (2 * sy)) for c in corners]
        else:  # bottom: seen from below, the same film-side orientation
            uv = [((c[0] + sx) / (2 * sx), (c[1] + sy) / (2 * sy)) for c in corners]
        vt += uv
        nv += 4
    lines += ["vt {:g} {:g}".format(*t) for t in vt]
    for q in range(6):
        a, b, c, d = (4 * q + k + 1 for k in range(4))
        lines += [f"f {a}/{a} {b}/{b} {c}/{c}", f"f {a}/{a} {c}/{c} {d}/{d}"]
    path.write_text("\n".join(lines) + "\n")
    path.with_suffix(".mtl").write_text(f"newmtl grid\nmap_Kd {texture_name}\n")


def main(argv=None) -> int:
    from PIL import Image

    argv = sys.argv[1:] if argv is None else argv
    out = Path(argv[0] if argv else "out/hydro_examples")
    out.mkdir(parents=True, exist_ok=True)
    Image.fromarray(latlong_texture()).save(out / "latlong.png")
    Image.fromarray(grid_texture()).save(out / "plate_grid.png")
    write_plate_obj(out / "plate_120x120x10.obj", "plate_grid.png")
    print(f"wrote {out}/latlong.png, {out}/plate_120x120x10.obj (+ .mtl, plate_grid.png)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
