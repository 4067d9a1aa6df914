// Surface tension as implicit mean-curvature flow (thesis §2.3.2, eq 2.4-2.7),
// the second operator of a step (Fig 2.2):
//
//     ∂X/∂t = γ Δ_S X                         (eq 2.4)
//     (M + γ dt L) D = -γ dt L X_old          (eq 2.5 for D = X_new - X_old)
//
// with M the mixed Voronoi areas and L the cotangent Laplacian (eq 2.6-2.7,
// geometry/cotangent_laplacian.h) of X_old, solved by the conjugate gradients
// of solvers/preconditioned_cg.h with IC(0) (solvers/incomplete_cholesky.h)
// on the x, y, z columns at once.
// Inputs: the drop mesh (X [mm], v [mm/s], attached vertices and their solid
// normals), γ [mm²/s], dt [s], the CG tolerance and iteration cap.
// Outputs: X += D, v += D/dt in place; CurvatureFlowStats.
#pragma once

#include "drops/drop_mesh.h"

namespace drops {

// §2.3.2 eq 2.5 in the SPD form (M + γ dt L) X_new = M X_old, solved for the
// displacement D = X_new - X_old: (M + γ dt L) D = -γ dt L X_old (so the CG
// tolerance is relative to the motion, not to the coordinates), by conjugate
// gradients with an incomplete-Cholesky preconditioner. Attached vertices are
// held (D = 0, the position constraint of §2.2), except a point contact (an
// attached vertex with no attached neighbour) that the flow takes off the
// solid: it moves and is detached. Then v += D/dt when update_velocity. γ [mm²/s]: with eq 2.4 a sphere's radius obeys r² = r0² - 4γt.
struct CurvatureFlowStats {
  int iterations = 0;     // largest CG iteration count over x, y, z
  double residual = 0;    // largest relative residual over x, y, z
  bool converged = true;
  int free_vertices = 0;
  int capped = 0;         // vertices whose displacement hit max_displacement
  int released = 0;       // point contacts (attached, no attached neighbour) the flow took off the solid
};
// max_displacement [mm] (<= 0: none) bounds |D| per vertex (stiff cases: a
// sliver's clamped cotangents can make one vertex jump).
// jacobi: diagonal instead of incomplete-Cholesky preconditioning (an option;
// the thesis uses IC).
// non_wetting (θr = θa = 180°): contact points are released like point contacts.
CurvatureFlowStats mean_curvature_flow(DropMesh &mesh, double gamma, double dt, double tol, int max_iterations,
                                       bool update_velocity, double max_displacement = 0.0, bool jacobi = false,
                                       bool non_wetting = false);

}  // namespace drops
