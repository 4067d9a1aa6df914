// Last-resort resampling of a drop whose mesh stays folded: the classical
// fallback of surface trackers (Müller 2009, "Fast and robust tracking of
// fluid surfaces"): when the explicit mesh degenerates, the surface is
// re-extracted from an inside/outside field. Not in the thesis (its remedy for
// a drop in mesh quality is the local η of §2.3.1, drops/fold_repair.cpp); a
// big merged drop running off the plate can keep a crumpled patch that the
// local repair leaves folded for many steps.
//
// Inside/outside: the generalized winding number w(p) = Σ Ω_f(p) / 4π of the
// drop's closed (possibly tangled) mesh, Ω_f the signed solid angle of face f
// seen from p (Van Oosterom & Strackee 1983). For a closed mesh w is an
// integer off the surface: 1 inside, 0 outside, 2 where a sheet has been
// pushed through the drop, -1 in a pocket turned inside out; {w > 1/2} is the
// liquid. Far clusters of faces are summed by their dipole term (the first
// order of Barill et al. 2018, "Fast winding numbers for soups and clouds"):
// the field only has to be right to within 1/2.
//
// Surface: marching tetrahedra on a regular grid over the drop's box + 2
// cells, every cube cut into the 6 tetrahedra around its (0,0,0)-(1,1,1)
// diagonal (the Kuhn triangulation: neighbouring cubes cut their common face
// along the same diagonal), so the zero set of the inside/outside labels is a
// closed, oriented 2-manifold; every edge of that triangulation joins a node
// p to p + d with d in {0,1}³ \ 0, so it has the id 7 node(p) + d - 1 and the
// vertices on it are shared by id (welded). A vertex sits where the segment
// of its grid edge crosses the old mesh at the crossing that takes w through
// 1/2 (on the old surface where it is clean); the midpoint where no such
// crossing is found. It takes the velocity of the old mesh there
// (barycentric in the crossed face; the nearest old vertex at a midpoint).
// Pockets of outside nodes not reached from the grid's border (cavities) are
// filled. The drop keeps its rest volume (the global volume correction
// restores the volume the resampling changed, in the next step).
// Units: mm, mm/s.
#pragma once
#include <vector>

#include "drops/drop_mesh.h"

namespace drops {

struct ResampleStats {
  int drops = 0;             // drops resampled
  int faces_before = 0, faces_after = 0;
  int grid_nodes = 0;
  double volume_before = 0, volume_after = 0;  // of the resampled drops [mm³]
};

// Resamples the listed drops (free ones: a drop with an attached vertex is
// skipped) at grid spacing `spacing` [mm]; the rest of the mesh is untouched.
// Vertices of the other drops keep their order; the new ones are appended.
ResampleStats resample_drops(DropMesh &mesh, const std::vector<int> &which, double spacing);

// Generalized winding number of the closed triangle mesh (V, F) at the points
// X (k,3): Σ_f Ω_f / 4π (1 inside, 0 outside a clean outward mesh). cluster >
// 0 [mm]: faces bucketed in cubes of that size, far cubes summed by their
// dipole term; 0: exact.
Eigen::VectorXd winding_numbers(const RowMatX3d &V, const RowMatX3i &F, const RowMatX3d &X, double cluster);

}  // namespace drops
