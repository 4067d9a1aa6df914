"""The undercut map of a placed mold (sim/thermoforming/undercut.py,
core/sheet/mold_undercut.h): the surface a sheet coming down vertically cannot
reach, against analytic areas.

- a mushroom (a cap wider than its stem): the stem's side and the cap's
  underside are undercut, exactly the polygonal prisms' areas; upside down
  (cap on the bed) nothing is;
- an inverted cone (wider at the top): its whole side faces down;
- height fields and drafted walls (a hemisphere, the thesis' truncated cone, a
  block with a vertical-walled cavity): no undercut;
- the base on the bed counts neither as undercut nor as surface;
- choosing the orientation: the mushroom stood on its cap has the least.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from manifold3d import Manifold

from tests import molds
from fabsim.sim.thermoforming.undercut import rotation_to_up, undercut_map, undercut_with_up

N = 48  # polygon sides of the cylinders


def polygon_area(r: float) -> float:
    return 0.5 * N * r * r * math.sin(2 * math.pi / N)


def polygon_side(r: float, h: float) -> float:
    return N * 2 * r * math.sin(math.pi / N) * h


def mushroom(r=6.0, stem=15.0, R=15.0, cap=8.0) -> Manifold:
    return Manifold.cylinder(stem + 1.0, r, r, N) + Manifold.cylinder(cap, R, R, N).translate((0.0, 0.0, stem))


def mesh(solid: Manifold):
    tm = molds.to_trimesh(solid)
    v = np.asarray(tm.vertices, float)
    v[:, 2] -= v[:, 2].min()
    return v, np.asarray(tm.faces, np.int32)


def test_mushroom_stem_side_and_cap_underside_are_undercut():
    r, stem, R, cap = 6.0, 15.0, 15.0, 8.0
    v, f = mesh(mushroom(r, stem, R, cap))
    u = undercut_map(v, f)
    expected = polygon_side(r, stem) + polygon_area(R) - polygon_area(r)
    surface = polygon_side(r, stem) + polygon_area(R) - polygon_area(r) + polygon_side(R, cap) + polygon_area(R)
    assert u.area_mm2 == pytest.approx(expected, rel=1e-6)
    assert u.surface_mm2 == pytest.approx(surface, rel=1e-6)
    assert u.fraction == pytest.approx(expected / surface, rel=1e-6)
    # per face: the cap's top and side are reachable, every face below the cap is not
    tri_z = v[f][:, :, 2]
    below_cap = (tri_z.max(axis=1) <= stem + 1e-9) & (tri_z.min(axis=1) > 1e-9)
    assert np.all(u.face_undercut[below_cap] == 1.0)
    assert np.all(u.face_undercut[tri_z.min(axis=1) >= stem + 1e-9] == 0.0)


def test_mushroom_upside_down_has_no_undercut():
    v, f = mesh(mushroom().mirror((0.0, 0.0, 1.0)))
    u = undercut_map(v, f)
    assert u.area_mm2 == 0.0
    assert u.surface_mm2 > 0


def test_inverted_cone_side_faces_down():
    h, r_bottom, r_top = 20.0, 8.0, 14.0
    v, f = mesh(Manifold.cylinder(h, r_bottom, r_top, N))
    u = undercut_map(v, f)
    # the lateral area of the polygonal frustum: N trapezoids with slant over the side's midline
    a_b, a_t = 2 * r_bottom * math.sin(math.pi / N), 2 * r_top * math.sin(math.pi / N)
    apothem_diff = (r_top - r_bottom) * math.cos(math.pi / N)
    side = N * 0.5 * (a_b + a_t) * math.hypot(h, apothem_diff)
    assert u.area_mm2 == pytest.approx(side, rel=1e-6)
    assert u.surface_mm2 == pytest.approx(side + polygon_area(r_top), rel=1e-6)


@pytest.mark.parametrize("solid", [molds.hemisphere_solid(), molds.truncated_cone_solid(), molds.deep_bowl_solid()],
                         ids=["hemisphere", "truncated_cone", "deep_bowl"])
def test_height_fields_have_no_undercut(solid):
    v, f = mesh(solid)
    u = undercut_map(v, f)
    assert u.area_mm2 == 0.0
    assert u.surface_mm2 > 0


def test_bed_height_leaves_the_base_out():
    v, f = mesh(molds.cube_solid(10.0))
    u = undercut_map(v, f, bed_z=0.0)
    assert u.surface_mm2 == pytest.approx(5 * 100.0, rel=1e-12)
    # the cube lifted off the bed: its bottom now faces down above it
    u2 = undercut_map(v + [0.0, 0.0, 2.0], f, bed_z=0.0)
    assert u2.area_mm2 == pytest.approx(100.0, rel=1e-12)
    assert u2.surface_mm2 == pytest.approx(600.0, rel=1e-12)


@pytest.mark.parametrize("up", [(0.0, 0.0, 1.0), (0.0, 0.0, -1.0), (1.0, 0.0, 0.0), (0.3, -0.5, 0.8)])
def test_rotation_to_up_takes_up_to_z(up):
    q = rotation_to_up(up)
    assert np.allclose(q @ (np.asarray(up) / np.linalg.norm(up)), [0.0, 0.0, 1.0])
    assert np.allclose(q @ q.T, np.eye(3)) and np.linalg.det(q) == pytest.approx(1.0)


def test_orientation_with_least_undercut_is_the_mushroom_upside_down():
    v, f = mesh(mushroom())
    ups = {"up": (0, 0, 1), "down": (0, 0, -1), "side": (1, 0, 0)}
    areas = {k: undercut_with_up(v, f, d).area_mm2 for k, d in ups.items()}
    assert areas["down"] == 0.0
    assert areas["up"] == pytest.approx(undercut_map(v, f).area_mm2, rel=1e-12)
    assert min(areas, key=areas.get) == "down"
