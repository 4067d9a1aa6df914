// Preconditioned conjugate gradients for A X = B with A symmetric positive
// definite, on K right-hand sides at once (Hestenes & Stiefel; the solver of
// the thesis' eq 2.5 with an incomplete-Cholesky preconditioner, and of the
// sheet's Newton steps, §4.3.2):
//
//     r = b - A x, z = M^-1 r, p = z
//     repeat:  α = rᵀz / pᵀAp,  x += α p,  r -= α A p
//              stop when ‖r‖ ≤ tol ‖b‖
//              z = M^-1 r,  β = rᵀz_new / rᵀz_old,  p = z + β p
//
// Inputs: the operator A(P, Q) (Q = A P) and preconditioner M(R, Z)
// (Z = M^-1 R) as callables on (n,K) blocks (K = 1: Eigen::VectorXd), B (n,K).
// Output: X (n,K); every column keeps its own step lengths and stops on its
// own residual, so solving K systems together costs one pass over A and M per
// iteration instead of K (the drops' x, y, z).
//
// Two callers, two conventions, kept exactly (PcgOptions):
// - drops (mean curvature flow): X starts at 0 with r = b, a column stops at
//   ‖r‖² ≤ tol²‖b‖² or at pᵀAp ≤ 0, the stopping iteration is counted;
// - sheet (Newton steps, which used Eigen::ConjugateGradient before and give
//   the same bits): r = b - A·0, stop at ‖r‖² < max(tol²‖b‖², DBL_MIN), no
//   curvature test, the stopping iteration not counted.
#pragma once
#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Core>

#include "solvers/sparse_csr.h"

namespace solvers {

struct PcgOptions {
  double tolerance = 1e-8;  // relative residual ‖r‖/‖b‖ per column
  int max_iterations = 200;
  bool strict_stop = false;             // ‖r‖² < threshold (else ≤)
  double threshold_floor = 0.0;         // threshold = max(tol²‖b‖², floor)
  bool count_stopping_iteration = true; // the iteration that stops the last column counts
  bool stop_on_nonpositive_curvature = true;  // pᵀAp ≤ 0 stops the column (α = 0)
  bool residual_from_product = false;   // r = b - A X with the given X, else X = 0 and r = b

  // The conventions of Eigen::ConjugateGradient (the sheet's Newton steps).
  static PcgOptions eigen_compatible(double tolerance, int max_iterations) {
    PcgOptions o;
    o.tolerance = tolerance;
    o.max_iterations = max_iterations;
    o.strict_stop = true;
    o.threshold_floor = std::numeric_limits<double>::min();
    o.count_stopping_iteration = false;
    o.stop_on_nonpositive_curvature = false;
    o.residual_from_product = true;
    return o;
  }
};

struct PcgResult {
  int iterations = 0;     // largest over the columns
  double residual = 0;    // largest relative residual ‖r‖/‖b‖ (0 when nothing had to be solved)
  bool converged = true;  // every column reached the tolerance
};

// Column-wise rᵀz and ‖r‖² in the summation order each caller had (the
// sheet's are Eigen's vector reductions, the drops' its column reductions).
template <int K>
Eigen::Array<double, K, 1> column_dots(const Block<K> &a, const Block<K> &b) {
  if constexpr (K == 1) return Eigen::Array<double, 1, 1>(a.dot(b));
  else return (a.array() * b.array()).colwise().sum().transpose();
}

template <int K>
Eigen::Array<double, K, 1> column_squared_norms(const Block<K> &a) {
  if constexpr (K == 1) return Eigen::Array<double, 1, 1>(a.squaredNorm());
  else return a.colwise().squaredNorm().transpose().array();
}

template <int K, class Op, class Precond>
PcgResult preconditioned_cg(const Op &A, const Precond &M, const Block<K> &B, Block<K> &X, const PcgOptions &o) {
  using Arr = Eigen::Array<double, K, 1>;
  PcgResult out;
  const Eigen::Index n = B.rows();
  Block<K> R, Z(n, K), P(n, K), Q(n, K);
  if (o.residual_from_product) {
    A(X, Q);
    R = B - Q;
  } else {
    X.setZero(n, K);
    R = B;
  }
  const Arr bnorm2 = column_squared_norms<K>(B);
  Arr rnorm2 = column_squared_norms<K>(R), threshold;
  auto reached = [&](int a) { return o.strict_stop ? rnorm2[a] < threshold[a] : rnorm2[a] <= threshold[a]; };
  Eigen::Array<bool, K, 1> active;
  for (int a = 0; a < K; ++a) {
    threshold[a] = std::max(o.tolerance * o.tolerance * bnorm2[a], o.threshold_floor);
    active[a] = bnorm2[a] > 0 && !reached(a);
  }
  if (!active.any()) return out;
  M(R, Z);
  P = Z;
  Arr rz = column_dots<K>(R, Z);
  int it = 0;
  for (; it < o.max_iterations && active.any(); ++it) {
    A(P, Q);
    const Arr pq = column_dots<K>(P, Q);
    Arr alpha = Arr::Zero();
    for (int a = 0; a < K; ++a)
      if (active[a] && (pq[a] > 0 || !o.stop_on_nonpositive_curvature)) alpha[a] = rz[a] / pq[a];
    for (Eigen::Index i = 0; i < n; ++i)
      for (int a = 0; a < K; ++a) {
        X(i, a) += alpha[a] * P(i, a);
        R(i, a) -= alpha[a] * Q(i, a);
      }
    rnorm2 = column_squared_norms<K>(R);
    for (int a = 0; a < K; ++a)
      if (active[a] && (reached(a) || (o.stop_on_nonpositive_curvature && !(pq[a] > 0)))) active[a] = false;
    if (!active.any()) {
      if (o.count_stopping_iteration) ++it;
      break;
    }
    M(R, Z);
    const Arr rz_new = column_dots<K>(R, Z);
    Arr beta = Arr::Zero();
    for (int a = 0; a < K; ++a)
      if (active[a]) beta[a] = rz_new[a] / rz[a];
    rz = rz_new;
    for (Eigen::Index i = 0; i < n; ++i)
      for (int a = 0; a < K; ++a)
        if (active[a]) P(i, a) = Z(i, a) + beta[a] * P(i, a);
  }
  out.iterations = it;
  for (int a = 0; a < K; ++a) {
    if (bnorm2[a] > 0) out.residual = std::max(out.residual, std::sqrt(rnorm2[a] / bnorm2[a]));
    if (active[a]) out.converged = false;
  }
  return out;
}

}  // namespace solvers
