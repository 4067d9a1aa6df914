// IC(0) factorisation (solvers/incomplete_cholesky.h).
#include "solvers/incomplete_cholesky.h"

namespace solvers {

void IncompleteCholesky0::factor(const CsrMatrix &K) {
  g.assign(K.val.size(), 0.0);
  gd.assign(K.n, 0.0);
  fixed = 0;
  for (int i = 0; i < K.n; ++i) {
    const int b = K.off[i], d = K.diag[i];
    for (int p = b; p < d; ++p) {
      const int k = K.col[p];
      // s = K_ik - Σ_{j<k} G_ij G_kj over the common columns j < k (sorted merge)
      double s = K.val[p];
      int qi = b, qk = K.off[k];
      const int ek = K.diag[k];
      while (qi < p && qk < ek) {
        const int ci = K.col[qi], ck = K.col[qk];
        if (ci == ck) s -= g[qi++] * g[qk++];
        else if (ci < ck) ++qi;
        else ++qk;
      }
      g[p] = s / gd[k];
    }
    double s = K.val[d];
    for (int p = b; p < d; ++p) s -= g[p] * g[p];
    if (!(s > 1e-3 * K.val[d])) {
      s = K.val[d];
      ++fixed;
    }
    gd[i] = std::sqrt(s);
  }
}

void IncompleteCholesky0::apply(const CsrMatrix &K, const Block<3> &R, Block<3> &Z) const {
  Z = R;
  for (int i = 0; i < K.n; ++i) {  // G y = r
    double z0 = Z(i, 0), z1 = Z(i, 1), z2 = Z(i, 2);
    for (int p = K.off[i]; p < K.diag[i]; ++p) {
      const double v = g[p];
      const double *y = Z.data() + 3 * K.col[p];
      z0 -= v * y[0];
      z1 -= v * y[1];
      z2 -= v * y[2];
    }
    const double inv = 1.0 / gd[i];
    Z(i, 0) = z0 * inv;
    Z(i, 1) = z1 * inv;
    Z(i, 2) = z2 * inv;
  }
  for (int i = K.n - 1; i >= 0; --i) {  // Gᵀ z = y, column-oriented on G's rows
    const double inv = 1.0 / gd[i];
    const double z0 = Z(i, 0) * inv, z1 = Z(i, 1) * inv, z2 = Z(i, 2) * inv;
    Z(i, 0) = z0;
    Z(i, 1) = z1;
    Z(i, 2) = z2;
    for (int p = K.off[i]; p < K.diag[i]; ++p) {
      const double v = g[p];
      double *y = Z.data() + 3 * K.col[p];
      y[0] -= v * z0;
      y[1] -= v * z1;
      y[2] -= v * z2;
    }
  }
}

}  // namespace solvers
