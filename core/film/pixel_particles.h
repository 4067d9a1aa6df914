// Pixel particles of the texture tracking (thesis §3.3.6, Algorithm 1 steps
// 8-9): one particle per printer pixel of the film, moved each time step with
// the film velocity interpolated (P1) from the vertices of the triangle that
// contains it. A particle no triangle of the current film mesh Ω contains has
// reached the contact line Γs during the step: the caller finds where it
// landed on the object (it knows the object; this file knows only 2D meshes).
//
// Point location: a uniform grid over the mesh's bounding box, each cell
// listing the triangles whose bounding box overlaps it (rebuilt every step,
// because Ω is re-triangulated every step). Particles come in pixel order, so
// neighbouring threads' queries hit the same cells.
#pragma once
#include <cstdint>
#include <vector>

#include "geometry/triangle_grid_2d.h"

namespace film {

// P (k,2) [mm] -> tri (k,) the containing triangle (-1: outside), bary (k,3)
// (0 where tri is -1).
void locate_points_2d(const geometry::TriangleGrid &grid, const double *P, int64_t k, int32_t *tri, double *bary);

// One explicit Euler step (Algorithm 1, step 9) of the floating particles
// (status 0) in place: each one inside the mesh gets P_prev = P, P += dt u(P)
// with u (n,2) [mm/s] the P1 film velocity; each one outside gets status 2
// and is not moved. Returns the sorted indices of those that left Ω.
std::vector<int64_t> advect_particles(const geometry::TriangleGrid &grid, const int32_t *F, const double *U,
                                      double *P, double *P_prev, uint8_t *status, int64_t k, double dt);

}  // namespace film
