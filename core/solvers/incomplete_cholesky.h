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

  // Z = (G Gᵀ)^-1 R for the three columns of the (n,3) block R at once
  // (the drops' x, y, z; one pass over the factor for all three).
  void apply(const CsrMatrix &K, const Block<3> &R, Block<3> &Z) const;
};

}  // namespace solvers
