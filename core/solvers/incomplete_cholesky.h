// Incomplete Cholesky factorisation IC(0) of a symmetric positive definite
// CsrMatrix, the preconditioner of the conjugate gradients in
// solvers/preconditioned_cg.h:
//
//     K ≈ G Gᵀ,   G lower triangular on K's own lower pattern (no fill, no
//                 reordering), stored row-wise on K's positions col < i plus
//                 its diagonal gd.
//
// Why IC(0) and not Eigen's thresholded IC with fill: on the drop meshes'
// one-ring pattern the factorisation costs about one CG iteration, where the
// fill of Eigen's cost more than its fewer iterations saved (measured).
// A pivot below 1e-3 of K's diagonal (K is SPD but not an M-matrix: obtuse
// triangles give positive off-diagonals) is replaced by K's diagonal: the
// preconditioner stays SPD, CG stays correct, only slower.
#pragma once
#include <cmath>
#include <vector>

#include "solvers/sparse_csr.h"

namespace solvers {

struct IncompleteCholesky0 {
  std::vector<double> g;   // same indexing as K.val (entries with col < row used)
  std::vector<double> gd;  // diagonal of G
  int fixed = 0;           // pivots replaced by K's diagonal

  void factor(const CsrMatrix &K);

  // Z = (G Gᵀ)^-1 R for every column of the (n,K) block R.
  template <int C>
  void apply(const CsrMatrix &K, const Block<C> &R, Block<C> &Z) const {
    Z = R;
    for (int i = 0; i < K.n; ++i) {  // G y = r
      double z[C];
      for (int a = 0; a < C; ++a) z[a] = Z(i, a);
      for (int p = K.off[i]; p < K.diag[i]; ++p) {
        const double v = g[p];
        const double *y = Z.data() + C * K.col[p];
        for (int a = 0; a < C; ++a) z[a] -= v * y[a];
      }
      const double inv = 1.0 / gd[i];
      for (int a = 0; a < C; ++a) Z(i, a) = z[a] * inv;
    }
    for (int i = K.n - 1; i >= 0; --i) {  // Gᵀ z = y, column-oriented on G's rows
      const double inv = 1.0 / gd[i];
      double z[C];
      for (int a = 0; a < C; ++a) z[a] = Z(i, a) * inv;
      for (int a = 0; a < C; ++a) Z(i, a) = z[a];
      for (int p = K.off[i]; p < K.diag[i]; ++p) {
        const double v = g[p];
        double *y = Z.data() + C * K.col[p];
        for (int a = 0; a < C; ++a) y[a] -= v * z[a];
      }
    }
  }
};

}  // namespace solvers
