// Stokes film (film/stokes_film.h, thesis §3.3.2, eq 3.2).
#include "film/stokes_film.h"

#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/SparseCholesky>

#include "geometry/cotangent_laplacian.h"

namespace film {

SpMat p1_stiffness(const double *V2, int n, const int32_t *F, int m) {
  // K_ij = (e_i·e_j)/(4|T|) summed over the triangles is the cotangent
  // Laplacian; its gradients exist only on triangles with area.
  for (int f = 0; f < m; ++f) {
    const int id[3] = {F[3 * f], F[3 * f + 1], F[3 * f + 2]};
    double e[3][2];
    for (int k = 0; k < 3; ++k) {  // edge opposite corner k: from k+1 to k+2
      const double *a = V2 + 2 * id[(k + 1) % 3], *b = V2 + 2 * id[(k + 2) % 3];
      e[k][0] = b[0] - a[0];
      e[k][1] = b[1] - a[1];
    }
    const double area = 0.5 * std::abs(e[0][0] * e[1][1] - e[0][1] * e[1][0]);
    const double scale = std::abs(e[0][0]) + std::abs(e[0][1]) + std::abs(e[1][0]) + std::abs(e[1][1]);
    if (!(area > 1e-14 * scale * scale))
      throw std::invalid_argument("laplace_p1_dirichlet: triangle " + std::to_string(f) +
                                  " has zero area");
  }
  return geometry::cotangent_laplacian_2d(V2, n, F, m, geometry::kNoClamp);
}

StokesSolution laplace_p1_dirichlet(const double *V2, int n, const int32_t *F, int nf, const int32_t *idx, int nb_,
                                    const double *val, int d) {
  for (int64_t i = 0; i < 3 * (int64_t)nf; ++i)
    if (F[i] < 0 || F[i] >= n) throw std::invalid_argument("laplace_p1_dirichlet: face index out of range");
  for (int i = 0; i < 2 * n; ++i)
    if (!std::isfinite(V2[i])) throw std::invalid_argument("laplace_p1_dirichlet: non-finite vertex coordinate");
  StokesSolution out;
  RowMatXd &U = out.U;
  U = RowMatXd::Zero(n, d);
  double &residual = out.residual;
  int &n_free = out.n_free;
  // -1: free; >= 0: row in `values`. Vertices no triangle uses are
  // fixed at 0, otherwise K_ff would be singular.
  std::vector<int> fixed(n, -2);
  for (int64_t i = 0; i < 3 * (int64_t)nf; ++i) fixed[F[i]] = -1;
  for (int i = 0; i < nb_; ++i) {
    const int v = idx[i];
    if (v < 0 || v >= n) throw std::invalid_argument("laplace_p1_dirichlet: fixed index out of range");
    fixed[v] = i;
  }
  std::vector<int> free_of(n, -1);
  for (int v = 0; v < n; ++v)
    if (fixed[v] == -1) free_of[v] = n_free++;
  for (int v = 0; v < n; ++v) {
    if (fixed[v] >= 0)
      for (int c = 0; c < d; ++c) {
        const double x = val[(int64_t)fixed[v] * d + c];
        if (!std::isfinite(x))
          throw std::invalid_argument("laplace_p1_dirichlet: non-finite boundary value");
        U(v, c) = x;
      }
  }
  if (n_free > 0) {
    const SpMat K = p1_stiffness(V2, n, F, nf);
    std::vector<Eigen::Triplet<double>> tff;
    tff.reserve(K.nonZeros());
    Eigen::MatrixXd rhs = Eigen::MatrixXd::Zero(n_free, d);
    for (int col = 0; col < K.outerSize(); ++col)
      for (SpMat::InnerIterator it(K, col); it; ++it) {
        const int r = (int)it.row(), fr = free_of[r], fc = free_of[col];
        if (fr < 0) continue;
        if (fc >= 0)
          tff.emplace_back(fr, fc, it.value());
        else
          for (int c = 0; c < d; ++c) rhs(fr, c) -= it.value() * U(col, c);
      }
    SpMat Kff(n_free, n_free);
    Kff.setFromTriplets(tff.begin(), tff.end());
    Eigen::SimplicialLDLT<SpMat> ldlt(Kff);
    if (ldlt.info() != Eigen::Success)
      throw std::runtime_error("laplace_p1_dirichlet: factorisation failed (a film piece without "
                               "any boundary value?)");
    const Eigen::MatrixXd uf = ldlt.solve(rhs);
    const double rn = rhs.cwiseAbs().maxCoeff();
    residual = (Kff * uf - rhs).cwiseAbs().maxCoeff() / (rn > 0 ? rn : 1.0);
    for (int v = 0; v < n; ++v)
      if (free_of[v] >= 0) U.row(v) = uf.row(free_of[v]);
  }
  return out;
}

}  // namespace film
