// Quasi-static equilibrium of the thermoforming sheet for one load step
// (thesis §4.3.2): Newton's method on the total potential
//
//   Pi(x) = sum_t A0 Psi(Fe)                         membrane, eq 4.1-4.2
//         + sum_v 1/2 k_r M_v (h0/2 - d(x_v))^2_+    mold contact, eq 4.8
//         + sum_v mu lambda_v f0(|u_t,v|)            Coulomb friction, eq 4.9
//         + p sum_t w_t V_t(x; x_start)                 air pressure, eq 4.10
//
// with a backtracking (Armijo) line search, each linear solve by conjugate
// gradients or a sparse LDL^T factorisation (both kept: the faster one is
// chosen by measurement, see benchmarks/). Fp is frozen within the step; the
// plastic update runs after it (sheet_membrane.cpp).
//
// Friction: eq 4.9 caps the tangential force at mu |f_r| and cancels it below
// the cap (stick). Written as a potential with the normal force lambda and the
// normal lagged at the step start and the tangential slip u_t measured from the
// step start, smoothed below a slip of eps (IPC's f0 mollifier), it becomes part
// of the same minimisation: below eps the force is -f_t (stick), above it has
// magnitude mu lambda (slide).
//
// Pressure: f = -p A n per triangle, split over its 3 vertices (eq 4.10). With
// V_t the signed volume of the prism a triangle sweeps from its position at the
// solve's start (closed by its three side walls, each split along a canonical
// diagonal so the walls of a shared edge cancel), f is the gradient of
// p sum_t w_t V_t: over a patch of loaded triangles only the walls on the
// patch's rim remain, so a per-triangle load weight w_t (0 or 1) keeps the
// pressure a potential the line search can use. With every w_t = 1 the sum is
// the volume under the sheet (its clamped rim does not move) up to a constant.
// w_t = 0 marks a triangle inside a fold (sheet_forming.py): the sheet has no
// self-contact (thesis §4.7), and a folded-over layer, sandwiched between two
// layers of sheet, carries no air pressure.
#pragma once
#include <string>
#include <vector>

#include "geometry/signed_distance_grid.h"
#include "sheet/elastoplastic_membrane.h"

namespace sheet {

struct NewtonSettings {
  int max_iterations = 50;
  double rtol = 1e-6;          // on ||g||_inf relative to the first iteration's
  double atol = 1e-9;          // absolute floor on ||g||_inf, N
  double stall_rtol = 1e-3;    // a stalled line search counts as converged below this relative residual
  std::string linear_solver = "ldlt";  // "ldlt" | "cg" | "cg_ic"
  double cg_tolerance = 1e-1;  // loosest relative residual of an inexact Newton step (measured: 0.1 beats 0.01)
  int cg_max_iterations = 2000;
  double max_step = 0.0;       // cap on one iteration's vertex displacement (mm); 0: none
  // contact (eq 4.8)
  double contact_stiffness = 0.0;  // k_r, N/mm^3; 0 switches contact off
  double contact_offset = 0.5;     // h0/2, mm
  int sdf_order = 1;               // 1 trilinear (thesis), 3 Catmull-Rom tricubic (C1)
  bool bed_contact = false;        // the bed z = bed_z as a second, analytic contact plane
  double bed_z = 0.0;
  // friction (eq 4.9)
  double friction_mu = 0.0;
  double friction_eps = 1e-2;      // slip (mm) below which the contact sticks
  // pressure (eq 4.10)
  double pressure = 0.0;           // N/mm^2, positive pushes along -n
};

struct Problem {
  int n = 0, m = 0;
  const double *x0 = nullptr;
  const int *faces = nullptr;
  const double *B = nullptr;  // (m,2,2) row-major
  const double *area0 = nullptr;
  const bool *fixed = nullptr;
  Material mat;
  geometry::SdfGridView sdf;
  const double *vertex_area = nullptr;   // (n,) lumped one-ring area / 3 (M in eq 4.8)
  const double *fric_lambda = nullptr;   // (n,) lagged normal force magnitude
  const double *fric_normal = nullptr;   // (n,3) lagged unit normal
  const double *fric_anchor = nullptr;   // (n,3) position at the step start
  const double *pressure_weight = nullptr;  // (m,) w_t of the pressure load; null: all 1
  int nh = 0;                            // bending hinges (sheet_bending.h)
  const int *hinges = nullptr;           // (nh,4): edge a-b, opposite c and d
  const double *hinge_k = nullptr;       // (nh,) k_e, N mm
  NewtonSettings s;
};

struct EvalOut {
  double energy = 0.0;
  double membrane = 0.0, contact = 0.0, friction = 0.0, pressure = 0.0;
  int contacts = 0;
};

struct NewtonInfo {
  bool converged = false;
  int iterations = 0;
  int linear_iterations = 0;
  int line_search_backtracks = 0;
  int regularisations = 0;
  double grad_norm_initial = 0.0;
  double grad_norm = 0.0;
  double energy = 0.0;
  double energy_membrane = 0.0, energy_contact = 0.0, energy_friction = 0.0, energy_pressure = 0.0;
  int contacts = 0;
  double time_assemble = 0.0, time_solve = 0.0, time_line_search = 0.0;
  std::vector<double> residuals;
  std::string reason;
  int worst_vertex = -1;  // where the residual is largest (diagnostics)
};

// Pi(x) (N mm) and, with g != nullptr, its gradient over all vertices (3n).
EvalOut forming_potential(const Problem &P, const std::vector<double> &x, std::vector<double> *g);

// One load step: Newton's method on Pi from x (updated in place, (3n,) mm).
NewtonInfo solve_load_step(const Problem &P, std::vector<double> &x);

// Signed volume (mm^3) swept by the triangles faces (m,3) moving from
// positions a (n,3) to b (n,3): the sum of each triangle's closed prism (the
// pressure potential's construction; shared side walls cancel).
double swept_volume(const int *faces, long m, const double *a, const double *b);

}  // namespace sheet
