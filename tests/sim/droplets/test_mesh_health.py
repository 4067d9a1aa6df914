"""Water drops (thesis ch. 2, issue 6): after every step of every scene the drop mesh is a
closed, consistently oriented 2-manifold with no NaN, and no triangle is turned over
against its neighbours (the pipeline's per-step check, core/drops/mesh_health.cpp, recorded in
report.error.mesh_health_worst / mesh_bad_steps).

Each scene runs a few hundred steps at a resolution a little coarser than its default so
the whole file stays within a minute. The causes fixed for this (see core/drops/external_forces.h,
core/drops/remesh.cpp): a free vertex landing on the drop's own wetted patch (held above it),
point contacts held under the flow (released), pinch-off fragments below the mesh
resolution (deleted), the faucet's sliver-subdivided start mesh (latitude rings); a fold the
local repair cannot undo gets the remeshing and the repair once or twice more
(report.bounded.remesh_repeated).
"""
import numpy as np
import pytest

from fabsim import _core
from fabsim.sim.droplets.inputs import DropletInputs
from fabsim.sim.droplets.simulation import droplets


@pytest.fixture(autouse=True)
def one_thread():
    _core.set_num_threads(1)


@pytest.fixture(scope="module")
def ball(tmp_path_factory):
    import trimesh

    path = tmp_path_factory.mktemp("model") / "ball.stl"
    trimesh.creation.icosphere(subdivisions=3, radius=2.0).export(path)
    return str(path)


SCENES = [
    ("shrinking-sphere", dict(frames=190)),
    ("sessile", dict(frames=300, edge_length=0.15, contact_angle=60.0)),
    ("sessile", dict(frames=300, edge_length=0.15, contact_angle=120.0)),
    ("two-drops", dict(frames=200, edge_length=0.12)),
    ("hydrophilic-impact", dict(frames=300, edge_length=0.12)),
    ("faucet", dict(frames=150)),
    ("drop-on-model", dict(frames=300, drops=3, edge_length=0.15, radius=0.5)),
    ("lotus-leaf", dict(frames=250, drops=4, edge_length=0.15)),
    ("rain-on-glass", dict(frames=300, drops=12, edge_length=0.15)),
]


@pytest.mark.parametrize("scene,kw", SCENES)
def test_every_step_leaves_a_closed_oriented_unfolded_mesh(scene, kw, ball):
    if scene == "drop-on-model":
        kw = dict(kw, model=ball)
    r = droplets(DropletInputs(scene=scene, **kw))
    e = r.report.data["error"]
    worst = e["mesh_health_worst"]
    assert r.report.data["performance"]["steps"] == kw["frames"]
    assert np.isfinite(r.V).all() and worst["non_finite_vertices"] == 0
    # closed oriented 2-manifold after every step
    assert worst["non_manifold_edges"] == 0 and worst["inconsistent_edges"] == 0
    # nothing turned over or collapsed to zero area after any step
    assert worst["inverted_faces"] == 0 and worst["degenerate_faces"] == 0, (e["mesh_bad_steps"], worst)
    assert e["mesh_bad_steps"] == 0
    assert r.report.data["bounded"]["remesh_repeated"] <= 0.05 * kw["frames"]   # rare, not every step


def test_a_vertex_landing_on_the_wetted_patch_is_held_above_it():
    """The cause of the impact scenes' contact-line folds: the thin rim of a spreading 30° drop
    comes down onto its own contact patch. Landing there would make a patch face that faces
    out of the solid; the vertex is held a tenth of an edge above the plane instead, free."""
    from fabsim.sim.droplets.shapes import cap_mesh

    V, F, _ = cap_mesh(1.0, 30.0, 0.1)
    m = _core.DropMesh(V, F)
    s = _core.DropSolids()
    s.add_plane([0, 0, 0], [0, 0, 1])
    first = _core.drop_solid_contact(m, s, 1e-3)
    assert first["film_held"] == 0 and first["attached"] > 0          # the base lands normally
    att = m.attached.astype(bool)
    # push the lowest ring of free vertices (inside the contact line) down through the plane
    free = np.flatnonzero(~att)
    low = free[np.argsort(m.V[free, 2])[:10]]
    V = m.V
    V[low, 2] = -1e-3
    m.V = V
    st = _core.drop_solid_contact(m, s, 1e-3)
    assert st["film_held"] == len(low)
    assert not m.attached[low].any() and np.all(m.V[low, 2] > 0)
    assert _core.drop_mesh_health(m)["inverted_faces"] == 0
