"""Multi-immersion on stiff and extreme cases: a dip direction close to the
horizontal, seam widths far below and far above the model's size, more dips than
the shape needs, and a thin sharp-edged plate whose film tears. Each run must
complete with finite stretch and weights that sum to 1 wherever film lands, or
stop with one clear input error; never NaN in a printed pattern."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh

from fabsim.sim.hydrographics.dip_stretch import TEAR_STRETCH
from fabsim.sim.errors import InputError
from fabsim.sim.hydrographics.inputs import MultiImmersionInputs
from fabsim.sim.hydrographics.multi_immersion import multi_immersion

FULL = {"dpi": 30, "depth_step_mm": 1.0, "contour_edge_mm": 1.5, "track_spacing_mm": 1.0}


def _mesh(tmp_path, name, m, max_edge=3.0):
    v, f = trimesh.remesh.subdivide_to_size(m.vertices, m.faces, max_edge=max_edge)
    p = tmp_path / name
    trimesh.Trimesh(v, f).export(p)
    return str(p)


def _check(res, n_dirs):
    got = res.segmentation.region >= 0
    assert got.mean() > 0.5
    w = res.weights
    assert w.shape[0] == n_dirs and np.isfinite(w).all()
    assert np.abs(w[:, got].sum(axis=0) - 1.0).max() < 1e-9
    assert np.all(w[:, ~got] == 0)
    for p in res.prints:
        assert np.isfinite(np.asarray(p.cmyk, dtype=float)).all()
    for d in res.dips:
        s = d.face_stretch[d.face_covered]
        assert np.isfinite(s).all() and s.min() > 0.0    # σ1 < 1 where the film is compressed
    return got


@pytest.fixture(scope="module")
def box(tmp_path_factory):
    return _mesh(tmp_path_factory.mktemp("stiff_multi"), "box.stl", trimesh.creation.box((40.0, 40.0, 30.0)))


def test_direction_close_to_the_horizontal(box):
    """3° below the horizontal: the mount turns the box almost on its side."""
    dirs = [(1.0, 0.0, -0.05), (-1.0, -1.0, -1.0)]
    try:
        res = multi_immersion(MultiImmersionInputs(model_path=box, directions=dirs, film_model="stokes",
                                                   full_settings=FULL))
    except InputError as exc:      # a clear stop is allowed, never a crash or a NaN
        assert exc.one_line()
        return
    _check(res, 2)


@pytest.mark.parametrize("seam", [0.01, 500.0])
def test_seam_width_far_below_and_far_above_the_model(box, seam):
    dirs = [(1.0, 1.0, -1.0), (-1.0, -1.0, -1.0)]
    res = multi_immersion(MultiImmersionInputs(model_path=box, directions=dirs, film_model="stokes",
                                               full_settings=FULL, seam_width_mm=seam))
    got = _check(res, 2)
    w = res.weights[:, got]
    if seam > 100:
        # H beyond the model: every vertex both films reach blends both dips
        lands = np.array([d.vertex_covered for d in res.dips])[:, got]
        two = lands.all(axis=0)
        assert two.any() and (w[:, two] > 0).all()
    else:
        # H far below the edge length: the cross-fade only touches the vertices next to the seam
        hard = (w.max(axis=0) > 1 - 1e-9).mean()
        assert hard > 0.9


def test_more_dips_than_the_shape_needs(tmp_path):
    """Six dips on a sphere: each vertex still takes one region, of a dip that reaches it,
    and no region stays under the minimum area."""
    path = _mesh(tmp_path, "sphere.stl", trimesh.creation.icosphere(subdivisions=3, radius=20.0), max_edge=4.0)
    dirs = [(0, 0, -1), (1, 0, -1), (-1, 0, -1), (0, 1, -1), (0, -1, -1), (1, 1, -1)]
    res = multi_immersion(MultiImmersionInputs(model_path=path, directions=dirs, film_model="stokes",
                                               full_settings=FULL))
    got = _check(res, 6)
    seg = res.segmentation
    assert np.all(seg.reached[seg.region[got], np.flatnonzero(got)])
    assert seg.labelling["islands"] == 0 and seg.labelling["regions"] <= seg.labelling["least_stretch_per_triangle"][
        "regions"]


def test_thin_sharp_plate_tears_bounded(tmp_path):
    """A 1.5 mm plate: the film wraps its sharp rim and tears; σ1 stays bounded (torn
    pixel triangles are left out), weights and patterns stay finite."""
    path = _mesh(tmp_path, "plate.stl", trimesh.creation.box((50.0, 50.0, 1.5)))
    dirs = [(1.0, 1.0, -1.0), (-1.0, -1.0, -1.0)]
    res = multi_immersion(MultiImmersionInputs(model_path=path, directions=dirs, film_model="stokes",
                                               full_settings=FULL))
    _check(res, 2)
    for d in res.dips:
        # pixel triangles with a 3D edge over TEAR_STRETCH pixels are left out; on the rest
        # (mapped legs a, b, a − b of at most that length) σ1 <= √2 · TEAR_STRETCH
        assert np.nanmax(d.face_stretch) <= np.sqrt(2.0) * TEAR_STRETCH + 1e-9
