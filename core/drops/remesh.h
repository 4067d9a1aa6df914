// Remeshing of the drop mesh (thesis §2.4.1) with the pinch-off splitting of
// §2.4.2 inside its short-edge removal; run after the deformation operators of
// §2.3 and the merge (§2.4.3) in each step. Units: mm.
#pragma once

#include "drops/drop_mesh.h"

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

}  // namespace drops
