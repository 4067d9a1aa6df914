// Nonlinear viscous sheet of the floating film (thesis §3.3.3, after Batty et
// al. 2012, "Discrete viscous sheets"): one implicit Euler step.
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
