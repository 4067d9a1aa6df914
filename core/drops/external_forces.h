// External forces on the drop mesh (thesis §2.3.1, the first operator of a
// step, Fig 2.2): gravity and inertia, solid contact with the inelastic update
//
//     v = v - ((v - v_s)·n) n                  (eq 2.1)
//
// and friction (eq 2.2), the rigid support of a resting drop (not in the
// thesis), viscous damping v = (1 - μ dt) v + η dt Δv (eq 2.3).
// Inputs: the drop mesh (X [mm], v [mm/s]), the solids, dt [s], g [mm/s²],
// friction [mm/s²], μ [1/s], η [mm²/s]. Outputs: v and X in place (each
// operator's output is the next one's input), the attached flags and solid
// normals/velocities of the vertices on a solid.
#pragma once
#include <Eigen/Core>

#include "drops/drop_mesh.h"
#include "drops/solids.h"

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

}  // namespace drops
