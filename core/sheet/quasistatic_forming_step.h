// Quasi-static equilibrium of the thermoforming sheet for one load step
// (thesis §4.3.2): the minimiser of the total potential Π of
// sheet/forming_potential.h (membrane, contact, friction, pressure) by
// Newton's method with a backtracking (Armijo) line search
// (solvers/newton_line_search.h). Each linear solve H dx = -g on the free
// vertices is a sparse LDLᵀ factorisation, conjugate gradients with 3x3
// block-Jacobi preconditioning, or CG with Eigen's incomplete Cholesky
// (solvers/preconditioned_cg.h; all kept: the faster one is chosen by
// measurement, see benchmarks/), with a Tikhonov shift raised when a solve
// fails. Fp is frozen within the step; the plastic update runs after it
// (sheet/elastoplastic_membrane.h).
//
// Inputs: Problem (sheet/forming_potential.h), x (3n) [mm] the step's start.
// Outputs: x the equilibrium [mm] (fixed vertices unchanged), NewtonInfo
// (converged, iterations, residuals |g|_inf [N], energies [N mm], timings [s]).
#pragma once
#include <limits>
#include <string>
#include <vector>

#include "sheet/forming_potential.h"

namespace sheet {

struct NewtonInfo {
  bool converged = false;
  int iterations = 0;
  int linear_iterations = 0;
  int line_search_backtracks = 0;
  int line_search_residual_judged = 0;  // trials the energy could not resolve, judged by the residual
  int regularisations = 0;
  double grad_norm_initial = 0.0;
  double grad_norm = 0.0;
  double energy = 0.0;
  double energy_initial = 0.0;  // Π at the start iterate [N mm]: the solve's descent is energy_initial - energy
  double energy_membrane = 0.0, energy_contact = 0.0, energy_friction = 0.0, energy_pressure = 0.0;
  int contacts = 0;
  double energy_self_contact = 0.0;  // Π_sc (sheet/sheet_self_contact.h) [N mm]
  int self_contact_max_active = 0;   // most pairs within d̂ at an iterate
  double self_contact_min_distance = std::numeric_limits<double>::infinity();  // [mm]
  int self_contact_capped_steps = 0; // iterations whose step CCD shortened
  int self_contact_searches = 0;     // candidate searches
  double time_self_contact_search = 0.0, time_self_contact_ccd = 0.0, time_self_contact_barrier = 0.0;  // s
  double time_assemble = 0.0, time_solve = 0.0, time_line_search = 0.0;
  std::vector<double> residuals;
  std::string reason;
  int worst_vertex = -1;  // where the residual is largest (diagnostics)
};

// One load step: x (3n) [mm] from the step's start to the minimiser of Π
// (in place; fixed vertices stay). Returns what the solve did (NewtonInfo).
NewtonInfo solve_load_step(const Problem &P, std::vector<double> &x);

}  // namespace sheet
