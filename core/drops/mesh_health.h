// Mesh health of the drop mesh: non-manifold edges, orientation, inverted and
// degenerate triangles (what the tests check after every step).
#pragma once
#include <vector>

#include "drops/drop_mesh.h"

namespace drops {

struct MeshHealth {
  int non_manifold_edges = 0;     // undirected edges with a face count other than 2
  int inconsistent_edges = 0;     // directed edges used twice (orientation flipped)
  int inverted_faces = 0;         // normal against the sum of its edge neighbours' normals
  int degenerate_faces = 0;       // zero area or a repeated vertex
  int non_finite_vertices = 0;
  int unused_vertices = 0;
  double min_angle_deg = 180;     // smallest triangle corner angle
};
// attached (optional): per-vertex flags; the contact line is then not
// compared across (a patch face next to a liquid face meets it at the contact
// angle, which may be far below 90°).
MeshHealth mesh_health(const RowMatX3d &V, const RowMatX3i &F, const std::vector<char> *attached = nullptr);

}  // namespace drops
