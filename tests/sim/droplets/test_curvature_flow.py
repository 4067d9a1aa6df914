"""Water drops (thesis ch. 2): mean-curvature flow against eq 2.4 and the core's geometry.

The references are analytic: a sphere under ∂x/∂t = γ Δ_S x (eq 2.4, the thesis'
convention) keeps its shape with r² = r0² − 4γt; the cotangent Laplacian of eq 2.6-2.7
reproduces the mean-curvature normal 2/r of a sphere; closed-mesh volumes and areas.
"""
import math

import numpy as np
import pytest

from fabsim import _core
from fabsim.sim.droplets.inputs import DropletInputs
from fabsim.sim.droplets.simulation import droplets
from fabsim.sim.droplets.shapes import sphere_mesh


@pytest.fixture(autouse=True)
def one_thread():
    _core.set_num_threads(1)


def test_cotan_laplacian_gives_sphere_mean_curvature():
    V, F = sphere_mesh(2.0, 0.08)
    m = _core.DropMesh(V, F)
    L, A = m.cotan_laplacian(), m.mixed_areas()
    assert abs(A.sum() - 4 * math.pi * 4.0) / (16 * math.pi) < 2e-3
    hn = -(L @ V) / A[:, None]             # Δ_S x = -M^-1 L x = -(2/r) n
    curv = np.einsum("ij,ij->i", hn, -V / 2.0)
    assert np.allclose(curv, 2 / 2.0, rtol=0.02)
    assert abs(L.sum()) < 1e-9             # rows sum to zero (eq 2.7)
    assert abs(m.volumes()[0] / (4 / 3 * math.pi * 8) - 1) < 5e-3


def _radius_run(edge, dt, gamma=1.0, r0=1.0):
    t_half = 3 * r0 ** 2 / (16 * gamma)      # r = r0/2
    r = droplets(DropletInputs(scene="shrinking-sphere", dt=dt, edge_length=edge, surface_tension=gamma,
                               radius=r0, frames=int(math.ceil(t_half / dt)) + 1))
    return r


def test_shrinking_sphere_follows_eq_2_4_until_half_radius():
    r = _radius_run(edge=0.07, dt=1e-3)
    e = r.report.data["error"]
    h = r.history
    assert h["radius_reference"][-1] <= 0.5 + 1e-9          # the run covered r0 -> r0/2
    assert e["radius_relative_error_max"] < 0.02
    # the check can fail: the other common convention dr/dt = -γ/r (r² = r0² − 2γt) is far off
    t, rad = np.array(h["t"]), np.array(h["radius"])
    keep = t < 3 / 16
    wrong = np.sqrt(1 - 2 * t[keep])
    assert np.max(np.abs(rad[keep] - wrong) / wrong) > 0.1
    assert e["inverted_triangles"] == 0
    assert r.report.data["operators"]["left_out"]["volume_correction"]
    assert r.report.data["mesh"]["triangles"] > 5000     # a fine mesh


def test_shrinking_sphere_with_remeshing_still_follows_eq_2_4():
    # the remesher (§2.4.1) coarsens the mesh as the sphere shrinks (edges below h/2 collapse)
    # without spoiling eq 2.4, and the mesh stays a closed manifold after every step
    t_half = 3 / 16
    r = droplets(DropletInputs(scene="shrinking-sphere", dt=1e-3, edge_length=0.07, remesh=True,
                               frames=int(math.ceil(t_half / 1e-3)) + 1))
    e = r.report.data["error"]
    assert r.report.data["topology"]["collapses"] > 1000
    assert r.report.data["mesh"]["triangles"] < 0.6 * r.report.data["mesh"]["triangles_over_time"][0]
    assert e["radius_relative_error_max"] < 0.02
    assert e["non_manifold_edges"] == 0 and e["inverted_triangles"] == 0 and e["mesh_bad_steps"] == 0


def test_shrinking_sphere_converges_first_order_in_dt_and_is_mesh_independent():
    e2 = _radius_run(edge=0.15, dt=2e-3).report.data["error"]["radius_relative_error_max"]
    e1 = _radius_run(edge=0.15, dt=1e-3).report.data["error"]["radius_relative_error_max"]
    e1_fine = _radius_run(edge=0.07, dt=1e-3).report.data["error"]["radius_relative_error_max"]
    assert 1.6 < e2 / e1 < 2.4                  # backward Euler: first order
    assert abs(e1_fine - e1) < 0.1 * e1         # the error is the time step's, not the mesh's


def test_curvature_flow_holds_attached_vertices_and_reports_cg():
    V, F = sphere_mesh(1.0, 0.15)
    m = _core.DropMesh(V, F)
    s = _core.DropSolids()
    s.add_plane([0, 0, -0.9], [0, 0, 1])
    n_att = _core.drop_solid_contact(m, s, 1e-3)["attached"]
    att = m.attached.astype(bool)
    assert n_att == att.sum() > 0
    assert np.all(m.V[att, 2] == pytest.approx(-0.9))
    before = m.V
    st = _core.drop_mean_curvature_flow(m, 1.0, 1e-3)
    assert st["converged"] and st["free_vertices"] == len(V) - n_att
    assert np.array_equal(m.V[att], before[att])
    assert np.linalg.norm(m.V[~att] - before[~att], axis=1).max() > 0


def test_bad_inputs_are_named():
    from fabsim.sim.errors import InputError

    with pytest.raises(InputError, match="scene"):
        droplets(DropletInputs(scene="nope"))
    with pytest.raises(InputError, match="contact-angle"):
        droplets(DropletInputs(scene="sessile", contact_angle=190))
    with pytest.raises(ValueError, match="F"):
        _core.DropMesh(np.zeros((3, 3)), np.array([[0, 1, 5]], dtype=np.int32))


def test_jacobi_and_incomplete_cholesky_give_the_same_step():
    V, F = sphere_mesh(1.0, 0.1)
    a, b = _core.DropMesh(V, F), _core.DropMesh(V, F)
    sa = _core.drop_mean_curvature_flow(a, 1.0, 1e-3, 1e-10, 200, True, 0.0, "ic")
    sb = _core.drop_mean_curvature_flow(b, 1.0, 1e-3, 1e-10, 200, True, 0.0, "jacobi")
    assert sa["converged"] and sb["converged"]
    assert np.abs(a.V - b.V).max() < 1e-9 * np.abs(a.V - V).max() * 1e3
    assert np.abs(a.V - V).max() > 1e-4                       # the step moved the surface
    with pytest.raises(ValueError, match="preconditioner"):
        _core.drop_mean_curvature_flow(a, 1.0, 1e-3, 1e-8, 200, True, 0.0, "lu")
