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

}  // namespace solvers
