// The topology operators of the water-drop method (thesis §2.4), run after the
// deformation operators of §2.3 in each step: merging first (§2.4.3), then the
// remeshing (§2.4.1) with the pinch-off splitting (§2.4.2) inside its short-edge
// removal. One concept per file:
//   drop_remesh.cpp      §2.4.1 heap-ordered collapse/split, Delaunay flips, adaptive
//                        sizing, protected contact line; §2.4.2 A–B–E cut, tetrahedron removal
//   drop_intersect.cpp   §2.4.3 per-drop bounding boxes and edge–face intersection tests
//                        (the Boolean union itself is done by manifold3d in sim/droplets_merge.py)
//   drop_mesh_check.cpp  mesh health: non-manifold edges, orientation, inverted and
//                        degenerate triangles (what the tests check after every step)
// Units: mm.
#pragma once
#include <utility>
#include <vector>

#include "drop_mesh.h"

namespace drops {

// §2.4.1. Edge lengths are weighted (Fig 2.10): an edge lying in a contact
// patch (both ends attached, not both contact points) counts as
// patch_weight × its length, so with patch_weight < 1 the patch is meshed
// coarser. Short edges (weighted length < l_min) are removed shortest first
// (min-heap), then long ones (> l_max) are split longest first (max-heap);
// both heaps are updated as neighbouring edges change. Then edges whose
// opposite-angle cotangent sum is negative (non-Delaunay, Fig 2.4) are flipped.
// Contact line (edges between two contact points) is never flipped; a collapse
// that touches it keeps the contact point where it is (or the midpoint of two).
// A collapse is refused when it would turn a face over or make an edge longer
// than l_max. With split_necks, a collapse of A–B blocked by a third common
// neighbour E (a neck, Fig 2.11a) cuts the mesh along A–B–E and caps both sides;
// a component that has shrunk to a tetrahedron is deleted (Fig 2.11b), and so
// is any component below the volume of a sphere of diameter 2 l_min (a fragment
// of a pinch-off too small for the mesh to represent).
// After the pass the mesh is compacted, drops are recomputed, and a drop that
// split shares its rest volume among its parts in proportion to their volumes.
struct RemeshParams {
  double l_min = 0.4;          // collapse below [mm] (thesis 0.04 cm)
  double l_max = 1.2;          // split above [mm] (thesis 3 l_min)
  double patch_weight = 1.0;   // length weight in the contact patch (<1: coarser patch)
  bool flips = true;
  bool split_necks = true;     // §2.4.2 pinch-off
  int max_operations = -1;     // bound on collapses + splits + flips per call (<= 0: 8 per face + 1000)
};

struct RemeshStats {
  int collapses = 0, splits = 0, flips = 0;
  int pinch_offs = 0;            // A–B–E cuts (§2.4.2)
  int tetrahedra_removed = 0;    // components deleted as tetrahedra
  int fragments_removed = 0;     // components below the volume of a sphere of diameter 2 l_min, deleted
  int refused_collapses = 0;     // blocked by geometry (would invert / over-stretch) or topology
  int drops_before = 0, drops_after = 0;
  double volume_removed = 0;     // rest volume of deleted components [mm³]
  bool capped = false;           // the pass stopped at its operation or split cap
};

RemeshStats remesh(DropMesh &mesh, const RemeshParams &p);

// The fold test of the repair (drop_fold_repair.cpp) and of the resampling trigger
// (drop_resample.cpp), the same as mesh_health's: face f's unit normal points against
// the sum of its edge neighbours' unit normals. fold_neighbours: the topology's face
// neighbours with pairs across the contact line (a patch face and a liquid face, a
// crease of the contact angle) cut to -1. N: (m,3) unit face normals, zero rows for
// degenerate faces (never folded).
RowMatX3i fold_neighbours(const DropMesh &mesh);
bool face_folded(const RowMatX3d &N, const RowMatX3i &nbr, int f);
std::vector<int> folded_faces(const DropMesh &mesh);

// §2.4.3 detection: pairs of drops (a < b) whose bounding boxes overlap and
// whose surfaces cross (some edge of one passes through a face of the other).
// cull_boxes = false tests every pair of drops on all their faces (the
// --all-operators comparison: what the per-drop boxes save).
std::vector<std::pair<int, int>> intersecting_drops(const DropMesh &mesh, bool cull_boxes = true);

// Axis-aligned bounding box of each drop: (k,3) lo and hi [mm].
void drop_bounds(const DropMesh &mesh, RowMatX3d &lo, RowMatX3d &hi);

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
