"""Eq 3.1, the film's contact-line velocity u = v_d n (1 - cos θ)/sin θ, against
hand values, and the water-plane cross-section it is evaluated on."""
from __future__ import annotations

import math

import numpy as np
import trimesh

from fabsim.sim.hydrographics.section import MeshSlicer, boundary_factor, theta_from_normal


def test_factor_hand_values():
    deg = np.array([0.0, 30.0, 60.0, 90.0, 120.0, 150.0])
    f, b = boundary_factor(np.radians(deg), np.radians(170.0))
    # (1 - cos θ)/sin θ by hand: 0, (1-√3/2)/(1/2), (1/2)/(√3/2), 1, (3/2)/(√3/2), (1+√3/2)/(1/2)
    hand = [0.0, 2 - math.sqrt(3), 1 / math.sqrt(3), 1.0, math.sqrt(3), 2 + math.sqrt(3)]
    assert np.allclose(f, hand, atol=1e-12)
    assert not b.any()
    f, b = boundary_factor(np.radians([175.0, 179.999, 180.0]), np.radians(170.0))
    assert np.all(b) and np.allclose(f, math.tan(math.radians(85.0)))
    assert np.all(np.isfinite(f))


def test_theta_from_outward_normal():
    n = np.array([[0, 0, -1.0], [1, 0, 0], [0, 0, 1.0], [0, -math.sin(math.radians(30)), -math.cos(math.radians(30))]])
    assert np.allclose(np.degrees(theta_from_normal(n)), [0, 90, 180, 30])


def test_sphere_section_eq31_values():
    """Sphere R = 40 resting on the water: at height z the contour is the circle of
    radius sqrt(R² - (z-R)²), θ = arccos((R - z)/R), u points to the axis with
    speed v_d tan(θ/2)."""
    R = 40.0
    s = trimesh.creation.icosphere(6, R)
    V = np.asarray(s.vertices) + [3.0, -2.0, R]
    sl = MeshSlicer(V, np.asarray(s.faces))
    for z in (5.0, 20.0, 40.0, 60.0, 75.0):
        sec = sl.section(z, edge_mm=1.0, theta_max=math.radians(170.0))
        assert len(sec.loops) == 1
        q = sec.loops[0] - [3.0, -2.0]
        r = np.linalg.norm(q, axis=1)
        r_exact = math.sqrt(R * R - (z - R) ** 2)
        assert np.allclose(r, r_exact, rtol=2e-3)
        edges = np.linalg.norm(np.roll(sec.loops[0], -1, axis=0) - sec.loops[0], axis=1)
        assert edges.max() <= 1.0 + 1e-9 and edges.min() > 0.5
        th = math.acos((R - z) / R)
        assert np.allclose(sec.theta[0], th, atol=math.radians(1.0))
        u = sec.velocity(5.0)[0]
        inward = -q / r[:, None]
        assert np.all(np.einsum("ij,ij->i", u / np.linalg.norm(u, axis=1)[:, None], inward) > 0.999)
        assert np.allclose(np.linalg.norm(u, axis=1), 5.0 * math.tan(th / 2), rtol=0.03)
        # counter-clockwise around the solid (object on the left)
        x, y = sec.loops[0][:, 0], sec.loops[0][:, 1]
        assert 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0


def test_tilted_plate_section_is_exact_and_has_corners():
    """A 120x120x10 plate dipped at 30°: flat faces give exact normals (no
    averaging across the rim), the corners of the section stay corners."""
    plate = trimesh.creation.box((120.0, 120.0, 10.0))
    rot = trimesh.transformations.rotation_matrix(math.radians(30.0), [1, 0, 0])
    plate.apply_transform(rot)
    V = np.asarray(plate.vertices)
    V = V - [0, 0, V[:, 2].min()]
    sl = MeshSlicer(V, np.asarray(plate.faces))
    sec = sl.section(30.0, edge_mm=1.0)
    assert len(sec.loops) == 1
    th = np.degrees(sec.theta[0])
    # bottom face normal tilted 30° from straight down, top face 150°, sides 90°
    vals = np.unique(np.round(th[np.abs(np.diff(np.r_[th, th[0]])) < 1e-9], 6))
    for expect in (30.0, 90.0, 150.0):
        assert np.any(np.abs(vals - expect) < 1e-6), (expect, vals)
    assert sec.bounded[0].sum() == 0


def test_two_loops_and_empty_section():
    a = trimesh.creation.icosphere(4, 10.0)
    b = a.copy()
    a.apply_translation([-30, 0, 10])
    b.apply_translation([30, 0, 10])
    m = trimesh.util.concatenate([a, b])
    sl = MeshSlicer(np.asarray(m.vertices), np.asarray(m.faces))
    assert len(sl.section(10.0).loops) == 2
    assert len(sl.section(25.0).loops) == 0
    # a torus cut through its hole: two nested loops, the inner one clockwise
    t = trimesh.creation.torus(30.0, 8.0)
    sl = MeshSlicer(np.asarray(t.vertices), np.asarray(t.faces))
    sec = sl.section(0.0)
    assert len(sec.loops) == 2
    areas = [0.5 * np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1]) for p in sec.loops]
    assert sorted(np.sign(areas)) == [-1, 1]
