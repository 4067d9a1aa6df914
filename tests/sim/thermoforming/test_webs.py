"""The web map of a formed sheet (sim/thermoforming/webs.py,
core/sheet/sheet_webs.h) on sheets shaped by hand with known geometry:

- two separate layers, one over the other at gap g = h0 over an overlap of
  known length: the web is the overlap on each layer widened by
  sqrt(r^2 - g^2) (r = 1.5 h0: the other layer's edge is still within r), its
  height the upper layer's; attached triangles are left out;
- a sheet folded back on itself (a hairpin, as over a blade): both legs are
  web but for the band near the fold, whose width follows from the
  rest-separation rule (2 r on the flat sheet);
- two layers passing through each other at right angles (no self-contact):
  a band of width 2 r on each around the crossing line;
- an open crease (90 degrees) and a flat sheet: no web.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from fabsim import _core
from tests.sheet_grids import strip, two_layers
from fabsim.sim.thermoforming.webs import REST_SEPARATION_OVER_GAP, WEB_GAP_OVER_H0, web_map

H0 = 1.0
R = WEB_GAP_OVER_H0 * H0


def test_two_layers_at_one_thickness_are_a_web_over_their_overlap():
    h, gap, length, width, shift = 0.25, H0, 20.0, 10.0, 10.0
    x, rest, f, m_a = two_layers(gap, h, length, width, shift)
    w = web_map(x, rest, f, np.zeros(len(x), bool), H0)
    reach = math.sqrt(R * R - gap * gap)  # beyond the other layer's edge, still within r
    expected = 2 * (length - shift + reach) * width
    assert w.area_mm2 == pytest.approx(expected, abs=2 * h * width)
    g = w.face_gap[w.face_web]
    assert np.all((g >= gap - 1e-9) & (g < R))
    assert w.height_max_mm == pytest.approx(5.0 + gap)
    assert shift - 1e-9 <= w.highest_at_mm[0] <= length + reach
    # the two layers are one web
    assert len(w.regions) == 1 and w.regions[0]["area_mm2"] == pytest.approx(w.area_mm2)
    assert set(np.unique(w.face_region[w.face_web])) == {0} and np.all(w.face_region[~w.face_web] == -1)


def test_two_webs_apart_are_listed_largest_first():
    x1, r1, f1, _ = two_layers(H0, shift=10.0)
    x2, r2, f2, _ = two_layers(H0, shift=15.0)      # a smaller overlap, somewhere else
    x2 = x2 + [0.0, 40.0, 10.0]
    r2 = r2 + [0.0, 1000.0]
    x, rest, f = np.r_[x1, x2], np.r_[r1, r2], np.r_[f1, f2 + len(x1)]
    w = web_map(x, rest, f, np.zeros(len(x), bool), H0)
    assert len(w.regions) == 2
    big, small = w.regions
    reach = math.sqrt(R * R - H0 * H0)
    assert big["area_mm2"] == pytest.approx(2 * (10.0 + reach) * 10.0, abs=2 * 0.25 * 10.0)
    assert small["area_mm2"] == pytest.approx(2 * (5.0 + reach) * 10.0, abs=2 * 0.25 * 10.0)
    assert big["height_max_mm"] == pytest.approx(5.0 + H0) and small["height_max_mm"] == pytest.approx(15.0 + H0)
    assert small["highest_at_mm"][1] > 40.0 > big["highest_at_mm"][1]
    assert w.height_max_mm == pytest.approx(15.0 + H0)


def test_attached_layer_is_not_web():
    x, rest, f, m_a = two_layers(H0)
    attached = np.zeros(len(x), bool)
    attached[: len(x) // 2] = True   # layer A lies on the mold
    w = web_map(x, rest, f, attached, H0)
    assert not w.face_web[:m_a].any()
    assert w.face_web[m_a:].any()
    # layer A's overlap is touching on the mold: the overlap widened by the reach, as above
    reach = math.sqrt(R * R - H0 * H0)
    assert w.on_mold_area_mm2 == pytest.approx((10.0 + reach) * 10.0, abs=0.25 * 10.0)
    assert w.height_max_mm == pytest.approx(5.0 + H0)


def test_layers_farther_apart_than_the_web_gap_are_not_a_web():
    x, rest, f, _ = two_layers(1.01 * R)
    w = web_map(x, rest, f, np.zeros(len(x), bool), H0)
    assert w.area_mm2 == 0.0 and w.highest_at_mm is None


def hairpin(leg: float, width: float, gap: float, h: float, top: float):
    """A strip folded back on itself: the top leg at z = top over [0, leg], a
    half circle of diameter gap, the bottom leg back to x = 0 at top - gap."""
    rho = 0.5 * gap
    bend = math.pi * rho
    rest, f = strip(2 * leg + bend, width, h)
    s = rest[:, 0]
    x = np.empty((len(s), 3))
    x[:, 1] = rest[:, 1]
    on_top, on_bend = s <= leg, (s > leg) & (s < leg + bend)
    x[on_top, 0], x[on_top, 2] = s[on_top], top
    phi = (s[on_bend] - leg) / rho
    x[on_bend, 0], x[on_bend, 2] = leg + rho * np.sin(phi), top - rho + rho * np.cos(phi)
    back = ~on_top & ~on_bend
    x[back, 0], x[back, 2] = leg - (s[back] - leg - bend), top - gap
    return x, rest, f


def test_hairpin_fold_is_a_web_but_for_the_band_at_the_fold():
    leg, width, gap, h, top = 12.0, 3.0, H0, 0.2, 8.0
    x, rest, f = hairpin(leg, width, gap, h, top)
    w = web_map(x, rest, f, np.zeros(len(x), bool), H0)
    # a leg point u before the bend pairs with the other leg up to sqrt(r^2 - g^2) farther on:
    # rest distance 2u + pi g/2 + that, which must exceed the rest separation
    sep = REST_SEPARATION_OVER_GAP * R
    u_min = 0.5 * (sep - 0.5 * math.pi * gap - math.sqrt(R * R - gap * gap))
    expected = 2 * (leg - u_min) * width
    assert w.area_mm2 == pytest.approx(expected, abs=2 * 2 * h * width)
    cx = x[f].mean(axis=1)
    assert not w.face_web[cx[:, 0] > leg].any()   # the bend itself is the crease, not a web
    to_bend = leg - cx[w.face_web, 0]
    assert u_min - h <= to_bend.min() <= u_min + h
    assert len(w.regions) == 1   # the legs meet only across the gap: one web
    assert w.height_max_mm == pytest.approx(top)


def test_layers_passing_through_each_other_are_a_web_around_the_crossing():
    h, width = 0.2, 3.0
    ra, fa = strip(20.0, width, h)
    xa = np.c_[ra[:, 0] - 10.0, ra[:, 1], np.full(len(ra), 10.0)]       # horizontal, x in [-10, 10]
    xb = np.c_[np.zeros(len(ra)), ra[:, 1], ra[:, 0]]                    # vertical, z in [0, 20]
    x, rest, f = np.r_[xa, xb], np.r_[ra, ra + [500.0, 0.0]], np.r_[fa, fa + len(ra)]
    w = web_map(x, rest, f, np.zeros(len(x), bool), H0)
    assert w.area_mm2 == pytest.approx(2 * 2 * R * width, abs=2 * 2 * h * width)
    assert w.height_max_mm == pytest.approx(10.0 + R, abs=h)


def test_open_crease_and_flat_sheet_have_no_web():
    rest, f = strip(20.0, 3.0, 0.2)
    s = rest[:, 0] - 10.0
    c = math.cos(math.pi / 4)
    crease = np.c_[s * c, rest[:, 1], np.abs(s) * c]     # 90 degrees between the sides
    flat = np.c_[rest, np.zeros(len(rest))]
    for x in (crease, flat):
        w = web_map(x, rest, f, np.zeros(len(x), bool), H0)
        assert w.area_mm2 == 0.0


def test_same_webs_on_one_and_two_threads():
    x, rest, f = hairpin(12.0, 3.0, H0, 0.2, 8.0)
    n = _core.get_num_threads()
    try:
        out = []
        for k in (1, 2):
            _core.set_num_threads(k)
            w = web_map(x, rest, f, np.zeros(len(x), bool), H0)
            out.append((w.face_gap, w.face_region))
    finally:
        _core.set_num_threads(n)
    np.testing.assert_array_equal(out[0][0], out[1][0])
    np.testing.assert_array_equal(out[0][1], out[1][1])
