// The deformation operators of the water-drop method (thesis §2.3), in the
// order one time step applies them (Fig 2.2). Each one updates the drop mesh's
// velocities v and positions x in place; the next takes them as input.
// One concept per file:
//   external_forces.cpp      §2.3.1  gravity, solid projection (eq 2.1), friction (eq 2.2),
//                                    viscous damping (eq 2.3)
//   mean_curvature_flow.cpp  §2.3.2  implicit mean-curvature flow (eq 2.4-2.7)
//   contact_angle.cpp        §2.3.3  contact line and boundary force (eq 2.8)
//   volume_correction.cpp    §2.3.4  rigid velocity, local (eq 2.9-2.11) and global correction
// Units: mm, s, angles in radians.
#pragma once
#include <Eigen/Core>
#include <vector>

#include "drop_mesh.h"
#include "drop_solids.h"

namespace drops {

// §2.3.1 gravity and inertia: v += g dt, then forward Euler x += v dt.
void gravity_step(DropMesh &mesh, const Eigen::Vector3d &g, double dt);

// §2.3.1 solids: every vertex within `tol` of a solid (or inside) is projected
// to the closest solid point, gets the inelastic update of eq 2.1
// v = v - ((v - v_s)·n) n, and is marked attached; attached vertices then get
// the friction of eq 2.2 on their velocity relative to the solid, with the
// per-step decrement ε = friction·dt (friction is a deceleration in mm/s², so
// the result does not change with the step), and x += (v_new - v_old) dt.
//
// A free vertex that reaches a solid lands only where the liquid surface can
// touch it: every face that its landing makes a contact-patch face (all
// corners on the solid) must face into the solid, as the patch does. A face
// that would face out of the solid is the drop's upper surface coming down
// onto its own wetted patch (the thin rim of a spreading hydrophilic drop):
// liquid lies between it and the solid, so it is no contact. Such a vertex
// (`film_held`) stays free, is put a tenth of the face's mean edge above the
// solid, and gets eq 2.1 on its velocity only if it moves into the solid.
// Without this the patch face it closes is turned over (the contact-line
// folds of the impact scenes).
struct SolidContactStats {
  int attached = 0;   // vertices on a solid after the step
  int film_held = 0;  // vertices kept off the wetted patch (above)
};
SolidContactStats solid_contact(DropMesh &mesh, const DropSolids &solids, double dt, double friction, double tol);

// Not in the thesis: the support a solid gives a drop resting on it. The drop
// model has no interior to carry the solid's push from the contact patch to
// the rest of the surface, so under gravity the free vertices would keep
// falling and the drop would squash without bound (the instability seen with
// g on). For each drop touching a solid, the component of its free vertices'
// mean velocity into the solid (along the mean contact normal) is removed from its free
// vertices, x moved back by that part of this step's motion; a tangential
// part (sliding down a tilted plate) is kept. Returns the largest normal
// speed removed [mm/s].
double rigid_support(DropMesh &mesh, double dt);

// §2.3.1 eq 2.3: v = (1 - μ dt) v + η dt Δv with the cotangent Laplace-Beltrami
// Δv = -M^-1 L v, then x += (v_new - v_old) dt. Attached vertices keep zero
// normal velocity relative to their solid. μ [1/s], η [mm²/s].
// The Laplacian term is explicit: η dt is capped at 0.25 min(A_i) (a stable
// explicit diffusion step) and the cap is reported through the return value
// (the η actually used).
double viscous_damping(DropMesh &mesh, double dt, double mu, double eta);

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

// §2.3.3: contact points are attached vertices with a non-attached neighbour.
// At each, the liquid normal n_L is the area-weighted normal of its incident
// liquid faces (faces with a non-attached corner); the angle θ between the
// solid normal and n_L estimates the contact angle. The boundary force of
// eq 2.8 along n_p (n_L projected on the solid) with receding θr and advancing
// θa angles and gain α [mm/s² per rad] updates v += f dt, x += f dt².
// apply = false only measures. Output: the contact vertices and their angles.
struct ContactAngles {
  std::vector<int> vertex;
  std::vector<double> theta;  // radians
  int sliding = 0;             // inside the band but sliding faster than pin_speed: not pinned
};
ContactAngles contact_angle(DropMesh &mesh, double theta_r, double theta_a, double alpha, double dt, bool apply,
                            double pin_speed);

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
