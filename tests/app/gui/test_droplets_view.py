"""`fabsim droplets SCENE --view` (sim/droplets/view.py): the live VTK view, on Xvfb, in child
processes (a VTK X window in this pytest process would take it down with the display).
A scripted mouse drag moves the wiper across rain-on-glass (synthesised VTK mouse events,
picked on the plate); the rendered image shows the drops and the wiper where they are;
`--view --frames N` closes by itself and writes the live run's report."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def _env(display):
    env = dict(os.environ)
    env.pop("QT_QPA_PLATFORM", None)
    env.pop("VTK_DEFAULT_OPENGL_WINDOW", None)
    env.update(DISPLAY=display, FABSIM_THREADS="1")
    return env


def test_view_drag_moves_the_wiper_and_draws_drops_and_wiper_where_they_are(xvfb_display, tmp_path):
    from PIL import Image

    r = subprocess.run([sys.executable, str(HERE / "_drops_view_case.py"), str(tmp_path), "120"],
                       env=_env(xvfb_display), capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, (r.stdout + r.stderr)[-3000:]
    assert "leaked" not in r.stderr, r.stderr[-3000:]   # nanobind: no core object outlived the view
    f = json.loads((tmp_path / "facts.json").read_text())
    live, wiper = f["live"], f["live"]["wiper"]
    # the drag reached the wiper (picks on the plate) and it followed to the drag's end,
    # at the per-step bound (the drag is far faster than 0.15 mm per step)
    assert live["mouse_picks"] > 10
    assert np.linalg.norm(np.subtract(f["wiper_center"], f["target_end"])) < 0.05
    assert wiper["wiper_steps_bounded"] > 50 and wiper["max_speed_mm_s"] <= 150.0 + 1e-6
    # it pushed the drops on its row and none is inside it
    assert wiper["drop_pushes"] > 0
    assert f["closest_vertex_to_wiper_mm"] > -0.01
    assert live["mesh_health_worst"]["non_manifold_edges"] == 0
    # the image: wiper colour at the wiper's projection and nowhere far from it
    img = np.asarray(Image.open(tmp_path / "view.png").convert("RGB")).astype(int)
    H, W = img.shape[:2]
    assert [W, H] == f["image_size"]
    red, green, blue = img[..., 0], img[..., 1], img[..., 2]
    orange = (red > 180) & (green > 60) & (green < 170) & (blue < 90)
    x, y = f["wiper_center_display"]
    row, col = int(round(H - 1 - y)), int(round(x))
    assert orange[row - 2:row + 3, col - 2:col + 3].mean() > 0.5
    cx = [p[0] for p in f["wiper_corners_display"]]
    cy = [H - 1 - p[1] for p in f["wiper_corners_display"]]
    ys, xs = np.nonzero(orange)
    assert xs.min() >= min(cx) - 3 and xs.max() <= max(cx) + 3 and ys.min() >= min(cy) - 3 and ys.max() <= max(cy) + 3
    # drop colour where each drop's vertices project (within a pixel), for the drops the
    # wiper does not cover: a drop dripping off the glass is a thin neck, its centroid
    # may miss its own pixels, its vertices do not
    water = (blue > red + 60) & (blue > 120)
    seen = 0
    for (x, y), verts in zip(f["drop_centroids_display"], f["drop_vertices_display"]):
        row, col = int(round(H - 1 - y)), int(round(x))
        if min(cx) - 3 <= col <= max(cx) + 3 and min(cy) - 3 <= row <= max(cy) + 3:
            continue
        on = [water[r - 1:r + 2, c - 1:c + 2].any() for c, r in
              ((int(round(vx)), int(round(H - 1 - vy))) for vx, vy in verts) if 1 <= r < H - 1 and 1 <= c < W - 1]
        if not on:
            continue
        assert np.mean(on) > 0.8, (x, y, np.mean(on))
        seen += 1
    assert seen >= 1
    assert water.sum() > 50


def test_view_with_frames_exits_by_itself_and_writes_its_report(xvfb_display, tmp_path):
    out = tmp_path / "live"
    r = subprocess.run([sys.executable, "-m", "fabsim", "droplets", "sessile", "--view", "--frames", "3",
                        "--out", str(out)], env=_env(xvfb_display), capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, (r.stdout + r.stderr)[-3000:]
    assert "leaked" not in r.stderr, r.stderr[-3000:]
    d = json.loads((out / "report.json").read_text())
    assert d["pipeline"] == "droplets-view" and d["ok"]
    assert d["live"]["frames"] == 3 and d["live"]["steps"] == 3
    assert d["live"]["steps_per_s_simulation"] > 0
    assert "wiper" in d["operators"]["left_out"]      # only on rain-on-glass


def test_view_without_a_display_is_one_clear_error(tmp_path):
    env = dict(os.environ)
    env.pop("DISPLAY", None)
    env.pop("WAYLAND_DISPLAY", None)
    r = subprocess.run([sys.executable, "-m", "fabsim", "droplets", "sessile", "--view", "--frames", "1"],
                       env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert "--view needs a display" in r.stderr
