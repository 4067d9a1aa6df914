"""Mesh and time-step refinement on the Ø80 mm sphere dipped north pole first
(issue 4): the landing points of the same film pixels converge as the contact
line edge, the film triangles and the depth step are refined together; the
northern half converges well, the southern half (strong stretch, the seam)
much more slowly. `fabsim bench` runs the finer levels (0.5 and 0.25 mm)."""
from __future__ import annotations

from fabsim.sim.bench.hydrographics import _sphere_inputs, meridian_shift
from fabsim.sim.hydrographics.pipeline import hydrograph


def test_sphere_latitudes_converge_under_refinement():
    levels = [(4.0, 1600.0, 4.0), (2.0, 400.0, 2.0), (1.0, 100.0, 1.0)]
    runs = [hydrograph(_sphere_inputs(dpi=15, contour_edge_mm=e, max_area_mm2=a, depth_step_mm=s))
            for e, a, s in levels]
    coarse = meridian_shift(runs[0], runs[2])
    mid = meridian_shift(runs[1], runs[2])
    n0, n1 = coarse["north"]["max_mm"], mid["north"]["max_mm"]
    # at least first order: halving everything at least ~halves the shift
    assert n0 > 1.6 * n1, (n0, n1)
    assert n1 < 1.0
    # the south is reported and is worse than the north (thesis: ~2 vs ~5 mm)
    assert mid["south"]["p99_mm"] > mid["north"]["p99_mm"]
