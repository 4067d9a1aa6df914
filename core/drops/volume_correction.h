// Volume correction (thesis §2.3.4, eq 2.9-2.11), the last deformation
// operator of a step (Fig 2.2):
//
//     a_i = u_i · n_i                          normal rate (eq 2.9)
//     ā_i = Σ_{j ∈ ring(i) ∪ i} A_j a_j / Σ A_j  (eq 2.10)
//     u_i -= ā_i n_i                           (eq 2.11)
//
// on the velocity u relative to each drop's rigid motion, then the global
// correction d = (V_rest - V) / A along the normals.
// Inputs: the drop mesh (X [mm], v [mm/s], rest volumes [mm³]), dt [s].
// Outputs: X, v in place; the rigid velocities in mesh.rigid_*; VolumeStats.
#pragma once
#include <vector>

#include "drops/drop_mesh.h"

namespace drops {

// §2.3.4: remove each drop's rigid velocity (translation + rotation about the
// area centroid, recorded in mesh.rigid_linear/rigid_angular) from v; the
// local correction (eq 2.9-2.11) removes from each free vertex the mixed-area
// weighted mean normal rate of its closed one-ring, x += Δv dt; the global
// correction moves every free vertex by d = ΔV/A along its normal, ΔV against
// the drop's rest volume, A the free area, and adds d/dt along the normal to
// the velocity (the corrected velocity field keeps the volume); then adds the
// rigid velocity back. Attached vertices are held.
struct VolumeStats {
  std::vector<double> volume_before, volume_after;  // per drop [mm³]
  double max_global_step = 0;                       // largest |d| [mm]
  int capped = 0;                                   // drops whose |d| hit 25 % of sqrt(area)
};
VolumeStats volume_correction(DropMesh &mesh, double dt, bool local, bool global);

}  // namespace drops
