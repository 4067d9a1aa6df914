// A symmetric sparse matrix in compressed rows, assembled on a fixed pattern
// (whole rows, columns sorted, the diagonal's position kept), and its product
// with a block of K right-hand sides at once.
//
// K (n,n): row i holds col[off[i] .. off[i+1]) with values val[...], and
// val[diag[i]] is K_ii. X, Y: (n,K) row-major blocks, one column per system.
#pragma once
#include <vector>

#include <Eigen/Core>

namespace solvers {

struct CsrMatrix {
  int n = 0;
  std::vector<int> off, col, diag;
  std::vector<double> val;
};

template <int K>
using Block = std::conditional_t<K == 1, Eigen::VectorXd, Eigen::Matrix<double, Eigen::Dynamic, K, Eigen::RowMajor>>;

// Y = A X. Rows run on the OpenMP threads for large systems only: below
// ~6000 rows the parallel region costs more than the product.
template <int K>
void multiply(const CsrMatrix &A, const Block<K> &X, Block<K> &Y) {
#pragma omp parallel for schedule(static) if (A.n > 6000)
  for (int i = 0; i < A.n; ++i) {
    double y[K] = {};
    for (int q = A.off[i]; q < A.off[i + 1]; ++q) {
      const double v = A.val[q];
      const double *x = X.data() + K * A.col[q];
      for (int a = 0; a < K; ++a) y[a] += v * x[a];
    }
    for (int a = 0; a < K; ++a) Y(i, a) = y[a];
  }
}

}  // namespace solvers
