// Merge detection of the drops (thesis §2.4.3): per-drop bounding boxes and
// edge–face intersection tests (the Boolean union itself is done by
// manifold3d in sim/droplets_merge.py). Units: mm.
#pragma once
#include <utility>
#include <vector>

#include "drops/drop_mesh.h"

namespace drops {

// §2.4.3 detection: pairs of drops (a < b) whose bounding boxes overlap and
// whose surfaces cross (some edge of one passes through a face of the other).
// cull_boxes = false tests every pair of drops on all their faces (the
// --all-operators comparison: what the per-drop boxes save).
std::vector<std::pair<int, int>> intersecting_drops(const DropMesh &mesh, bool cull_boxes = true);

// Axis-aligned bounding box of each drop: (k,3) lo and hi [mm].
void drop_bounds(const DropMesh &mesh, RowMatX3d &lo, RowMatX3d &hi);

}  // namespace drops
