"""The nonlinear viscous sheet (thesis §3.3.3, eq 3.3-3.5) against exact
solutions, and against the Stokes model: they agree where the film stretches
little and differ where it stretches a lot (Fig 3.14, an inverted U)."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh

from fabsim import _core
from fabsim.resources import model_path
from fabsim.sim.hydrographics.film import FilmFrame, boundary_values, mesh_film_domain
from fabsim.sim.hydrographics.pixel_map import LANDED, stretch_on_grid
from fabsim.sim.hydrographics.section import MeshSlicer
from fabsim.sim.hydrographics.inputs import HydrographInputs
from fabsim.sim.hydrographics.pipeline import hydrograph

from tests.sim.hydrographics.test_laplace import l2_error, rates


def _cylinder_step(edge, dt, a=15.0, b=60.0, v_d=5.0, rho=0.0):
    cyl = trimesh.creation.cylinder(radius=a, height=40.0, sections=2048)
    sec = MeshSlicer(np.asarray(cyl.vertices) + [0, 0, 20.0], np.asarray(cyl.faces)).section(20.0, edge_mm=edge)
    outline = FilmFrame("circle", 2 * b, 2 * b, b).outline(spacing_mm=edge)
    mesh = mesh_film_domain(outline, sec.loops, max_area_mm2=0.5 * edge * edge)
    fixed, vals = boundary_values(mesh, len(outline), sec.loops, sec.velocity(v_d))
    U, iters, g, conv = _core.viscous_sheet_step(mesh.V2, mesh.F, np.full(len(mesh.F), 0.5),
                                                 np.zeros((len(mesh.V2), 2)), fixed, vals, dt, 1.82 * 0.1 / dt, 0.5,
                                                 rho)
    A, B = np.linalg.solve(np.array([[a, 1 / a], [b, 1 / b]]), [-v_d, 0.0])

    def exact(x):
        r = np.hypot(x[:, 0], x[:, 1])
        return ((A * r + B / r) / r)[:, None] * x

    return l2_error(mesh.V2, mesh.F, np.asarray(U), exact), conv, iters


def test_cylinder_radial_flow_second_order():
    """Small steps: Green strain -> linear viscous sheet, whose axisymmetric flow
    is the same A·r + B/r as Stokes' (∇² u = ∇(∇·u) for a radial field)."""
    edges = [4.0, 2.0, 1.0]
    out = [_cylinder_step(e, dt=1e-3) for e in edges]
    errs = [o[0] for o in out]
    assert all(o[1] for o in out) and all(o[2] <= 6 for o in out)
    r = rates(edges, errs)
    assert np.all(r > 1.8), (errs, r)


def test_green_strain_is_first_order_in_the_step():
    """The per-step Green strain adds an O(dt) departure from the linear flow:
    halving dt (at fixed viscosity) halves it."""
    e1 = _cylinder_step(2.0, dt=0.2)[0]
    e2 = _cylinder_step(2.0, dt=0.1)[0]
    e0 = _cylinder_step(2.0, dt=1e-4)[0]  # the mesh's own error
    d1, d2 = e1 - e0, e2 - e0
    assert d1 > 0 and d2 > 0
    assert 1.6 < d1 / d2 < 2.4, (e0, e1, e2)


def test_homogeneous_stretch_patch_test():
    """Boundary data of a homogeneous deformation: the nonlinear solution is that
    deformation exactly (every triangle has the same F, the forces cancel)."""
    outline = FilmFrame("rect", 40, 30).outline(5.0)
    mesh = mesh_film_domain(outline, [], max_area_mm2=6.0)
    L = np.array([[0.8, 0.3], [-0.1, 0.5]])  # velocity gradient, 1/s
    fixed = np.flatnonzero(mesh.marker > 0).astype(np.int32)
    dt = 0.5  # large strains per step: Green strain fully nonlinear
    U, iters, g, conv = _core.viscous_sheet_step(mesh.V2, mesh.F, np.full(len(mesh.F), 0.5),
                                                 np.zeros((len(mesh.V2), 2)), fixed, mesh.V2[fixed] @ L.T, dt, 1.0,
                                                 0.5, 0.0)
    assert conv
    assert np.allclose(np.asarray(U), mesh.V2 @ L.T, atol=1e-8)


def _pixel_stretch(res):
    return stretch_on_grid(res.landed_point, res.status == LANDED, res.pixel_mm, res.pixel_mm, 4.0)


@pytest.fixture(scope="module")
def inverted_u(tmp_path_factory):
    """Fig 3.14's object: two legs go in first, the bridge between them last;
    the film between the legs is stretched hard."""
    legs = [trimesh.creation.box((16, 30, 40), transform=trimesh.transformations.translation_matrix((x, 0, 20)))
            for x in (-30, 30)]
    top = trimesh.creation.box((76, 30, 10), transform=trimesh.transformations.translation_matrix((0, 0, 45)))
    u = trimesh.boolean.union(legs + [top], engine="manifold")
    u.apply_transform(trimesh.transformations.rotation_matrix(np.pi, (1, 0, 0)))
    p = tmp_path_factory.mktemp("u") / "inverted_u.stl"
    u.export(p)
    runs = {fm: hydrograph(HydrographInputs(model_path=str(p), dpi=25, film_model=fm, depth_step_mm=2.0,
                                            ink_thickness=False, preview=False))
            for fm in ("stokes", "viscous")}
    return runs


def test_viscous_and_stokes_agree_at_small_stretch_differ_at_large(inverted_u):
    s, v = inverted_u["stokes"], inverted_u["viscous"]
    assert v.report.data["film_model"]["used"] == "viscous"
    assert "viscous_sheet" in v.report.data["operators"]["used"]
    both = (s.status == LANDED) & (v.status == LANDED)
    d = np.linalg.norm(s.landed_point - v.landed_point, axis=2)
    sig = _pixel_stretch(s)
    small = both & (sig <= 1.3)
    large = both & (sig >= 2.0)
    assert small.sum() > 1000 and large.sum() > 300
    # where the Stokes model is trusted (stretch rate <= 0.3, §3.3.5.2) the two
    # land within a pixel (1 mm) of each other for most of the film; where the
    # film between the legs stretches, they are millimetres apart
    assert np.percentile(d[small], 75) < 0.5
    assert np.median(d[large]) > 2.0
    assert np.median(d[large]) > 5 * np.median(d[small])
    assert np.all(np.isfinite(v.landed_point[v.status == LANDED]))


def test_auto_applies_the_stretch_rule():
    """The thesis' rule (§3.3.5.2): keep Stokes while the largest local stretch
    rate stays <= the limit (0.3), else simulate again with the viscous sheet.
    The Ø80 mm sphere stretches far beyond 0.3 (its southern half); a raised
    limit keeps the Stokes result."""
    common = dict(model_path=str(model_path("earth", "earth_sphere.obj")), scale=40.0, pose=(180, 0, 0, 0, 0, 0),
                  dpi=10, depth_step_mm=2.0, contour_edge_mm=2.0, film_model="auto", preview=False)
    r = hydrograph(HydrographInputs(**common))
    fm = r.report.data["film_model"]
    assert fm["used"] == "viscous" and fm["stokes_stretch_rate_max"] > 0.3 and fm["passes"] == ["stokes", "viscous"]
    assert "> 0.3" in fm["reason"]
    assert "ink_thickness" in r.report.data["operators"]["used"]
    limit = fm["stokes_stretch_rate_max"] + 0.5
    r = hydrograph(HydrographInputs(stokes_stretch_limit=limit, **common))
    fm = r.report.data["film_model"]
    assert fm["used"] == "stokes" and fm["passes"] == ["stokes"] and "<=" in fm["reason"]
    assert "viscous_sheet" in r.report.data["operators"]["left_out"]
    assert "ink_thickness" in r.report.data["operators"]["left_out"]
