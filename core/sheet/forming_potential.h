// The total potential Π of the thermoforming sheet in one load step (thesis
// §4.3.2), the energy the quasi-static Newton solve minimises
// (sheet/quasistatic_forming_step.h):
//
//   Π(x) = Σ_t A0 Ψ(Fe)                          membrane, eq 4.1-4.2 (sheet/stvk_membrane.h)
//        + Σ_e 1/2 k_e θ_e²                       bending hinges, optional (sheet/bending_hinges.h)
//        + Σ_v 1/2 k_r M_v (h0/2 - d(x_v))²₊      mold contact, eq 4.8 (d: geometry/signed_distance_grid.h)
//                                                 (and the bed and the chamber's side walls, same penalty)
//        + Σ_v μ λ_v f0(|u_t,v|)                  Coulomb friction, eq 4.9
//        + p Σ_t w_t V_t(x; x_start)              air pressure, eq 4.10
//
// Inputs (Problem): positions x (n,3) [mm] and the step's start x0 (n,3);
// faces (m,3); B (m,2,2) = Dm^-1 Fp^-1; rest areas (m,) [mm²]; fixed (n,);
// the lumped contact areas M (n,) [mm²]; the mold's SDF; the lagged friction
// data (λ (n,) [N], normal (n,3), anchor (n,3) [mm]); hinges (k,4) with k_e
// (k,) [N mm]; pressure weights w (m,); the settings (k_r [N/mm³], h0/2 [mm],
// μ, ε [mm], p [N/mm²]).
// Outputs: Π [N mm] and its terms, the gradient (3n) [N] over all vertices,
// the values of the PSD Hessian on the free DOFs in a CSR pattern built once
// per solve (Assembly).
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

#include <Eigen/Sparse>

#include "geometry/signed_distance_grid.h"
#include "sheet/elastoplastic_membrane.h"

namespace sheet {

using SpMatR = Eigen::SparseMatrix<double, Eigen::RowMajor, int>;
using SpMatC = Eigen::SparseMatrix<double, Eigen::ColMajor, int>;

// The settings of one load step: the terms of Π and its Newton solve
// (Python: fabsim._core.NewtonSettings). Units mm, N.
struct NewtonSettings {
  int max_iterations = 50;
  double rtol = 1e-6;          // on ||g||_inf relative to the first iteration's
  double atol = 1e-9;          // absolute floor on ||g||_inf, N
  double stall_rtol = 1e-3;    // a stalled line search counts as converged below this relative residual
  // a line-search trial whose energy change is below this relative round-off is judged by its
  // residual (solvers::NewtonOptions::residual_fallback_rtol); < 0: the energy alone decides
  double residual_fallback_rtol = 1e-12;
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
  // the forming chamber's side walls under the clamp frame, |x| = |y| = frame_half (mm): the sheet
  // inside the frame cannot pass under the clamp; 0: no walls (free inflation has no chamber floor)
  double frame_half = 0.0;
  // friction (eq 4.9)
  double friction_mu = 0.0;
  double friction_eps = 1e-2;      // slip (mm) below which the contact sticks
  // pressure (eq 4.10)
  double pressure = 0.0;           // N/mm^2, positive pushes along -n
  // self-contact (sheet/sheet_self_contact.h); either <= 0 switches it off
  double self_contact_dhat = 0.0;  // activation distance d̂, mm
  double self_contact_kappa = 0.0; // barrier stiffness κ, N/mm
};

// One load step's data, by pointer into the caller's arrays (row-major).
struct Problem {
  int n = 0, m = 0;                      // vertices, triangles
  const double *x0 = nullptr;            // (n,3) the solve's start (the pressure's swept volumes) [mm]
  const int *faces = nullptr;
  const double *B = nullptr;             // (m,2,2) Dm^-1 Fp^-1 per triangle
  const double *area0 = nullptr;         // (m,) rest areas [mm²]
  const bool *fixed = nullptr;           // (n,) clamped vertices
  Material mat;                          // ks = Y h0/(1-nu²) [N/mm], nu
  geometry::SdfGridView sdf;             // the mold (empty: no contact)
  const double *vertex_area = nullptr;   // (n,) lumped one-ring area / 3 (M in eq 4.8)
  const double *fric_lambda = nullptr;   // (n,) lagged normal force magnitude
  const double *fric_normal = nullptr;   // (n,3) lagged unit normal
  const double *fric_anchor = nullptr;   // (n,3) position at the step start
  const double *pressure_weight = nullptr;  // (m,) w_t of the pressure load; null: all 1
  int nh = 0;                            // bending hinges (sheet/bending_hinges.h)
  const int *hinges = nullptr;           // (nh,4): edge a-b, opposite c and d
  const double *hinge_k = nullptr;       // (nh,) k_e, N mm
  NewtonSettings s;
};

// Π and its terms [N mm] (bending counts as membrane), and the number of
// active contact penalties.
struct EvalOut {
  double energy = 0.0;
  double membrane = 0.0, contact = 0.0, friction = 0.0, pressure = 0.0;
  double self_contact = 0.0;  // added by the Newton solve (sheet/sheet_self_contact.h)
  int contacts = 0;
};

// The free-vertex numbering and the CSR pattern of the free-DOF Hessian, built
// once per solve; each element's slots make assembly a scatter.
struct Assembly {
  std::vector<int> free_id;   // vertex -> free index or -1
  std::vector<int> free_vtx;  // free index -> vertex
  SpMatR H;
  std::vector<int> face_slot; // (m, 3, 3, 3): value offset of row r of block (a,b), -1 if not free
  std::vector<int> diag_slot; // (nf, 3): offset of the diagonal block's row r, column 0
  std::vector<int> hinge_slot; // (nh, 4, 4, 3) like face_slot, for bending hinges
};

// Numbers the free vertices and builds A.H's pattern and every element's slots.
void build_pattern(const Problem &P, Assembly &A);

// Π at x; with g != nullptr also its gradient over all vertices (3n), with A
// also A->H's values (free DOFs only). elem_g, elem_h: per-element scratch.
EvalOut evaluate(const Problem &P, const std::vector<double> &x, std::vector<double> *g, Assembly *A,
                 std::vector<double> &elem_g, std::vector<double> &elem_h);

// max |g| over the free DOFs [N]; worst (optional): the vertex where it is.
double free_inf_norm(const std::vector<double> &g, const Assembly &A, int *worst = nullptr);

// Π (N mm) and, with g != nullptr, its gradient over all vertices (3n).
EvalOut forming_potential(const Problem &P, const std::vector<double> &x, std::vector<double> *g);

// Signed volume (mm^3) swept by the triangles faces (m,3) moving from
// positions a (n,3) to b (n,3): the sum of each triangle's closed prism (the
// pressure potential's construction; shared side walls cancel).
double swept_volume(const int *faces, long m, const double *a, const double *b);

}  // namespace sheet
