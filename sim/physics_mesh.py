"""How fine the physics needs a model's surface, and the simplification of a big
scan down to it (issue 17 part 3).

Every physics consumer samples the surface on a grid or a contour coarser than a
scan's triangles: thermoforming's mold SDF (2 mm voxels by default), the undercut
and air-pocket analysis (on the SDF's scale), hydrographics' film contour Γs
(1 mm edges by default). A surface whose triangles have edges of about half that
step carries every feature the physics can see; a scan's 2 million triangles only
cost time and memory there. Colour is another matter: it is looked up on the full
mesh (model_io.full_resolution_site), never on the simplified one.

Arrays: vertices (n,3) float64 mm, faces (m,3) integer vertex indices.
"""
from __future__ import annotations

import math

import fast_simplification
import numpy as np

# area of an equilateral triangle of edge 1
EQUILATERAL_AREA = math.sqrt(3.0) / 4.0
# the physics' step over the edge length the simplified surface keeps: half the step
EDGE_PER_STEP = 0.5
# simplify only a mesh with more than this many times the target's triangles: below,
# the time saved is small and the mesh the user gave is worth keeping
SIMPLIFY_ABOVE = 2.0
# fast-simplification's aggressiveness (its default): higher collapses faster, less evenly
AGGRESSIVENESS = 7


def target_triangles(area_mm2: float, step_mm: float) -> int:
    """The triangles a surface of `area_mm2` needs for a physics sampling it every
    `step_mm` (SDF voxel, film contour edge): equilateral triangles of edge
    EDGE_PER_STEP * step_mm cover it. At least 1000 (a small part keeps its shape)."""
    edge = EDGE_PER_STEP * float(step_mm)
    return max(1000, int(math.ceil(float(area_mm2) / (EQUILATERAL_AREA * edge * edge))))


def needs_simplifying(n_triangles: int, target: int) -> bool:
    """True when a mesh of `n_triangles` is much finer (SIMPLIFY_ABOVE times) than `target`."""
    return n_triangles > SIMPLIFY_ABOVE * target


def simplified_surface(vertices: np.ndarray, faces: np.ndarray, target: int) -> tuple[np.ndarray, np.ndarray]:
    """Quadric edge collapse (fast-simplification, Fast-Quadric-Mesh-Simplification) of
    a closed surface to about `target` triangles. Returns (vertices (k,3) float64 mm,
    faces (t,3) int64); the caller checks the result is still closed and manifold
    (edge collapses can pinch a high-valence vertex)."""
    reduction = 1.0 - float(target) / float(len(faces))
    v, f = fast_simplification.simplify(np.ascontiguousarray(vertices, dtype=np.float64),
                                        np.ascontiguousarray(faces, dtype=np.int32),
                                        target_reduction=min(max(reduction, 0.0), 0.999), agg=AGGRESSIVENESS)
    return np.asarray(v, dtype=np.float64), np.asarray(f, dtype=np.int64)
