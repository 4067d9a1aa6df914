// Nonlinear viscous sheet of the floating film (thesis §3.3.3, after Batty et
// al. 2012, "Discrete viscous sheets"): one implicit Euler step of
//
//     ρ u̇ + f_int(x) = 0                                          (eq 3.3)
//     W_m = Y h / (2(1-ν²)) ((1-ν) tr(ε²) + ν tr(ε)²)              (eq 3.4)
//     f_int = ∇_x ∫_Ω W_m dS                                        (eq 3.5)
//
// as the minimiser of Φ(d) = Σ_T A_T W_m(F_T) + Σ_i m_i |d_i - dt u0_i|² / (2 dt²)
// over the displacement d of the step (Newton, solvers/newton_line_search.h;
// W_m the StVK energy of sheet/stvk_membrane.h; details in viscous_sheet.cpp).
//
// Inputs:  X (n,2) [mm] film vertices at the step's start (the rest state:
//          Stokes-Rayleigh), F (m,3) triangles, h (m,) thickness [mm],
//          U0 (n,2) [mm/s] velocity carried from the last step (inertia and
//          initial guess), fixed (k,) Dirichlet vertices with velocities
//          values (k,2) [mm/s] (eq 3.1 on Γs, 0 on the taped frame Γv),
//          dt [s], Y [MPa], ν, ρ [kg/m³]; Newton stops at
//          |grad| <= tol |grad_0| or after max_iter iterations.
// Outputs: U (n,2) [mm/s] = d/dt, Newton iterations, the final relative
//          gradient, whether it converged. Throws std::invalid_argument on
//          bad input, std::runtime_error when the system is singular (a film
//          piece without any boundary).
#pragma once
#include <cstdint>

#include <Eigen/Core>

namespace film {

using RowMatXd = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

struct ViscousStep {
  RowMatXd U;                    // (n,2) [mm/s] = displacement / dt
  int iterations = 0;            // Newton iterations
  double relative_gradient = 0;  // |grad| / |grad_0| at the last iteration
  bool converged = false;
};

ViscousStep viscous_sheet_step(const double *X, int n, const int32_t *F, int m, const double *h, const double *U0,
                               const int32_t *fixed, int k, const double *values, double dt, double Y, double nu,
                               double rho_kg_m3, double tol, int max_iter);

}  // namespace film
