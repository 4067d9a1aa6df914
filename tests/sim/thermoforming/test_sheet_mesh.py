"""Sheet rest mesh: outline, orientation, quality, sizes, input validation."""
import math

import numpy as np
import pytest

from fabsim.sim.errors import InputError
from fabsim.sim.thermoforming.sheet_mesh import SheetMesh, mesh_quality, mesh_sheet


def _boundary_vertices_from_topology(faces, n):
    """Vertices on edges used by exactly one triangle (independent of Triangle's markers)."""
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    uniq, count = np.unique(e, axis=0, return_counts=True)
    on = np.zeros(n, bool)
    on[uniq[count == 1].ravel()] = True
    return on, uniq[count == 1]


def _angles(xy, faces):
    p = xy[faces]
    out = []
    for i in range(3):
        a = p[:, (i + 1) % 3] - p[:, i]
        b = p[:, (i + 2) % 3] - p[:, i]
        c = (a * b).sum(1) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1)
        out.append(np.degrees(np.arccos(np.clip(c, -1, 1))))
    return np.stack(out, 1)


def _check_common(m: SheetMesh, max_area, min_angle):
    n = len(m.rest_xy)
    assert m.rest_xy.dtype == np.float64 and m.rest_xy.shape == (n, 2)
    assert m.faces.dtype == np.int32 and m.faces.shape[1] == 3
    assert m.boundary.dtype == bool and m.boundary.shape == (n,)
    # Every vertex used, counter-clockwise, quality as requested.
    assert np.array_equal(np.unique(m.faces), np.arange(n))
    e1 = m.rest_xy[m.faces[:, 1]] - m.rest_xy[m.faces[:, 0]]
    e2 = m.rest_xy[m.faces[:, 2]] - m.rest_xy[m.faces[:, 0]]
    area = 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    assert np.all(area > 0)
    assert area.max() <= max_area * (1 + 1e-9)
    assert _angles(m.rest_xy, m.faces).min() >= min_angle - 1e-9
    # A disc: Euler characteristic 1.
    on, bedges = _boundary_vertices_from_topology(m.faces, n)
    n_edges = (3 * len(m.faces) + len(bedges)) // 2
    assert n - n_edges + len(m.faces) == 1
    assert np.array_equal(on, m.boundary)
    q = mesh_quality(m)
    assert q["n_vertices"] == n and q["n_faces"] == len(m.faces)
    assert q["max_area_mm2"] == pytest.approx(area.max(), rel=1e-12)
    assert q["min_angle_deg"] == pytest.approx(_angles(m.rest_xy, m.faces).min(), abs=1e-7)
    return area


def test_square_thesis_mesh():
    m = mesh_sheet("square", 110.0, 2.0, 30.0)
    area = _check_common(m, 2.0, 30.0)
    assert m.shape == "square" and m.size_mm == 110.0
    assert area.sum() == pytest.approx(110.0 ** 2, rel=1e-12)
    b = m.rest_xy[m.boundary]
    # Clamped vertices exactly on the square, interior strictly inside.
    assert np.all(np.max(np.abs(b), axis=1) == 55.0)
    assert np.all(np.max(np.abs(m.rest_xy[~m.boundary]), axis=1) < 55.0)
    for corner in [(-55, -55), (55, -55), (55, 55), (-55, 55)]:
        assert np.any(np.all(m.rest_xy == corner, axis=1))
    # Thesis: 5148 vertices / 10058 triangles with its Triangle build; ours is
    # within ~10 % (Triangle's refinement order differs between versions).
    assert 0.9 * 5148 < len(m.rest_xy) < 1.1 * 5148
    assert 0.9 * 10058 < len(m.faces) < 1.1 * 10058


def test_circle_boundary_on_circle():
    m = mesh_sheet("circle", 110.0, 2.0)
    area = _check_common(m, 2.0, 30.0)
    radius = np.hypot(*m.rest_xy.T)
    assert np.allclose(radius[m.boundary], 55.0, rtol=0, atol=1e-12)
    assert np.all(radius[~m.boundary] < 55.0)
    nb = m.boundary.sum()
    # Polygon area of a regular nb-gon inscribed in the circle.
    assert area.sum() == pytest.approx(0.5 * nb * 55.0 ** 2 * math.sin(2 * math.pi / nb), rel=1e-12)
    # Boundary chords close to the interior edge length of a 2 mm² equilateral triangle.
    chord = 2 * 55.0 * math.sin(math.pi / nb)
    assert 0.8 * math.sqrt(8 / math.sqrt(3)) < chord <= math.sqrt(8 / math.sqrt(3))


@pytest.mark.parametrize("shape,size,area,angle", [
    ("square", 110.0, 4.0, 30.0), ("square", 50.0, 1.0, 25.0),
    ("circle", 30.0, 0.5, 33.0), ("circle", 3.0, 2.0, 30.0)])
def test_other_sizes(shape, size, area, angle):
    _check_common(mesh_sheet(shape, size, area, angle), area, angle)


def test_refinement_scales_counts():
    n = [len(mesh_sheet("square", 110.0, a).faces) for a in (4.0, 2.0, 1.0)]
    assert 1.8 < n[1] / n[0] < 2.2 and 1.8 < n[2] / n[1] < 2.2


@pytest.mark.parametrize("kwargs", [
    dict(shape="hexagon"), dict(size_mm=0.0), dict(size_mm=-5.0), dict(size_mm=float("nan")),
    dict(max_area_mm2=0.0), dict(max_area_mm2=-1.0), dict(min_angle_deg=0.0),
    dict(min_angle_deg=35.0), dict(min_angle_deg=float("inf"))])
def test_bad_input(kwargs):
    with pytest.raises(InputError) as err:
        mesh_sheet(**kwargs)
    assert err.value.path is None


def test_circle_retry_keeps_boundary_on_circle(monkeypatch):
    # A far too coarse polygon makes Triangle split boundary chords (points off
    # the circle); mesh_sheet must refine the polygon instead of keeping them.
    import fabsim.sim.thermoforming.sheet_mesh as sm
    monkeypatch.setattr(sm, "target_edge_length", lambda a: 6.0 * math.sqrt(a))
    m = sm.mesh_sheet("circle", 40.0, 2.0)
    assert np.allclose(np.hypot(*m.rest_xy[m.boundary].T), 20.0, rtol=0, atol=1e-12)
    assert mesh_quality(m)["min_angle_deg"] >= 30.0 - 1e-9
