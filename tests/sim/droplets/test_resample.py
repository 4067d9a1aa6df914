"""The last-resort resampling of a folded drop (core/drops/resample.cpp, Müller 2009): the
generalized winding number against its exact values on a clean sphere, a pleated (self-
overlapping, folded) sphere re-extracted by marching tetrahedra into a closed, oriented
manifold of the untangled sphere's volume and centroid, and a clean run never resampling."""
import numpy as np
import pytest

from fabsim import _core
from fabsim.sim.droplets.shapes import sphere_mesh
from fabsim.sim.droplets.simulation import FOLD_CREASE_DEG, droplets
from fabsim.sim.droplets.inputs import DropletInputs

from tests.sim.droplets.test_fold_repair import pleated_sphere

H = 0.1          # the spheres' edge length [mm]
SPACING = 0.7 * H


def _health_clean(mesh):
    h = _core.drop_mesh_health(mesh)
    return {k: v for k, v in h.items() if k != "min_angle_deg" and v}


def _centroid(V, F):
    """Volume centroid of a closed outward mesh (signed tetrahedra from the origin)."""
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    vol = np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0
    return (vol[:, None] * (a + b + c) / 4.0).sum(axis=0) / vol.sum()


def _points(rng, r0, r1, k=200):
    d = rng.normal(size=(k, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    return d * rng.uniform(r0, r1, size=(k, 1))


@pytest.mark.parametrize("cluster", [0.0, 4 * SPACING])
def test_winding_number_is_one_inside_and_zero_outside_a_clean_sphere(cluster):
    V, F = sphere_mesh(1.0, H)
    rng = np.random.default_rng(1)
    inside, outside = _points(rng, 0.0, 0.85), _points(rng, 1.15, 3.0)
    w_in = _core.drop_winding_numbers(V, F, inside, cluster)
    w_out = _core.drop_winding_numbers(V, F, outside, cluster)
    tol = 1e-9 if cluster == 0 else 0.05   # far clusters by their dipole term: within 1/2 is what counts
    np.testing.assert_allclose(w_in, 1.0, atol=tol)
    np.testing.assert_allclose(w_out, 0.0, atol=tol)
    # the orientation gives the sign: the same sphere turned inside out
    np.testing.assert_allclose(_core.drop_winding_numbers(V, F[:, ::-1].copy(), inside, cluster), -1.0, atol=tol)


def test_winding_number_is_about_one_inside_thepleated_sphere():
    V, F = pleated_sphere(0.4, 2.0, 0.2)
    assert len(_core.drop_folded_faces(_core.DropMesh(V, F))) > 0   # tangled
    rng = np.random.default_rng(2)
    w_in = _core.drop_winding_numbers(V, F, _points(rng, 0.0, 0.5), 4 * SPACING)
    w_out = _core.drop_winding_numbers(V, F, _points(rng, 1.3, 3.0), 4 * SPACING)
    np.testing.assert_allclose(w_in, 1.0, atol=0.05)
    np.testing.assert_allclose(w_out, 0.0, atol=0.05)


@pytest.mark.parametrize("pleat", [(0.4, 2.0, 0.2, False), (0.4, 1.4, 0.4, True)])
def test_apleated_sphere_is_resampled_into_a_closed_oriented_manifold(pleat):
    theta1, theta2, k, crumple = pleat
    V, F = pleated_sphere(theta1, theta2, k)
    mesh = _core.DropMesh(V, F)
    if crumple:   # what the plain corner moves leave of this pleat: a crumpled patch
        assert _core.drop_repair_folds(mesh, 20, FOLD_CREASE_DEG, 0)["remaining"] > 0
    assert len(_core.drop_folded_faces(mesh)) > 0
    rest = list(mesh.rest_volume)
    Vs, Fs = sphere_mesh(1.0, H)
    v_sphere = _core.DropMesh(Vs, Fs).volumes()[0]
    st = _core.drop_resample(mesh, [0], SPACING)
    assert st["drops"] == 1 and st["faces_after"] > 0
    assert _health_clean(mesh) == {}                              # closed, oriented, manifold, no fold
    assert mesh.n_drops == 1
    assert mesh.rest_volume == pytest.approx(rest)                # the rest volume is kept
    assert mesh.volumes()[0] == pytest.approx(v_sphere, rel=0.03)
    V2, F2 = np.asarray(mesh.V), np.asarray(mesh.F)
    assert np.linalg.norm(_centroid(V2, F2) - _centroid(Vs, Fs)) < 0.02
    # the pipeline's sequence after it: one remesh pass (the slivers), then the fold repair
    _core.drop_remesh(mesh, 0.5 * H, 1.5 * H)
    _core.drop_repair_folds(mesh, 100, FOLD_CREASE_DEG, 3)
    assert _health_clean(mesh) == {}
    assert mesh.volumes()[0] == pytest.approx(v_sphere, rel=0.03)


def test_resampling_carries_the_velocity_and_leaves_the_other_drops_alone():
    Va, Fa = pleated_sphere(0.4, 2.0, 0.2)
    Vb, Fb = sphere_mesh(0.5, H, center=(3.0, 0.0, 0.0))
    V = np.r_[Va, Vb]
    F = np.r_[Fa, Fb + len(Va)].astype(np.int32)
    mesh = _core.DropMesh(V, F)
    u = np.zeros_like(V)
    u[: len(Va)] = [300.0, 0.0, -50.0]                           # the tangled drop in rigid motion
    u[len(Va):] = [0.0, 7.0, 0.0]
    mesh.velocity = u
    rest = list(mesh.rest_volume)
    st = _core.drop_resample(mesh, [0], SPACING)
    assert st["drops"] == 1
    V2, U2, dv = np.asarray(mesh.V), np.asarray(mesh.velocity), np.asarray(mesh.drop_of_vertex)
    other = np.linalg.norm(V2 - [3.0, 0.0, 0.0], axis=1) < 0.6
    np.testing.assert_array_equal(V2[other], Vb)                  # kept, in order
    np.testing.assert_array_equal(U2[other], u[len(Va):])
    np.testing.assert_allclose(U2[~other], np.tile([300.0, 0.0, -50.0], ((~other).sum(), 1)), atol=1e-9)
    assert mesh.n_drops == 2
    d_other = dv[other][0]
    assert mesh.rest_volume[d_other] == pytest.approx(rest[1])
    assert mesh.rest_volume[1 - d_other] == pytest.approx(rest[0])


def test_a_drop_touching_a_solid_is_not_resampled():
    V, F = pleated_sphere(0.4, 2.0, 0.2)
    mesh = _core.DropMesh(V, F)
    s = _core.DropSolids()
    s.add_plane([0, 0, -0.99], [0, 0, 1])                       # the south pole rests on it
    _core.drop_solid_contact(mesh, s, 1e-3, 0.0)
    assert np.asarray(mesh.attached).any()
    V0 = np.asarray(mesh.V).copy()
    assert _core.drop_resample(mesh, [0], SPACING)["drops"] == 0
    np.testing.assert_array_equal(np.asarray(mesh.V), V0)


def test_a_clean_run_never_resamples():
    r = droplets(DropletInputs(scene="two-drops", frames=120, edge_length=0.12))
    d = r.report.data
    assert d["bounded"]["drops_resampled"] == 0
    assert d["topology"]["drops_resampled"] == 0
    assert d["error"]["mesh_bad_steps"] == 0
