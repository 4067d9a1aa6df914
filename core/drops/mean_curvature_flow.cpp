// Implicit mean-curvature flow = surface tension (thesis §2.3.2, eq 2.4-2.7).
//
// Desbrun et al.'s semi-implicit step (I + γ dt M^-1 L) X_new = X_old (eq 2.5),
// multiplied by M to make it symmetric positive definite, and written for the
// displacement D = X_new - X_old:
//     (M + γ dt L) D = -γ dt L X_old
// M: lumped mixed-area mass matrix, L: cotangent Laplacian (eq 2.6-2.7), both
// evaluated on X_old. Solved by CG with an incomplete-Cholesky preconditioner
// as in the thesis, warm-started from zero motion.
//
// Speed (50k triangles at 30 steps/s on two cores): L's pattern comes from the
// mesh's cached topology; the incomplete Cholesky is IC(0) on K's own
// one-ring pattern (no fill, no reordering: the factorisation costs about one
// CG iteration, where Eigen's thresholded IC with fill cost more than its
// fewer iterations saved); the three coordinates are solved together, one
// pass over K and over the factor per iteration for all three (each keeps its
// own step lengths and stops on its own residual); the products with K run on
// the OpenMP threads.
#include <algorithm>
#include <cmath>
#include <vector>
#include <stdexcept>
#include <string>

#include "drops/mean_curvature_flow.h"

namespace drops {

namespace {

// Symmetric sparse K in CSR (whole rows, sorted), with the diagonal's position.
struct Csr {
  int n = 0;
  std::vector<int> off, col, diag;
  std::vector<double> val;
};

using Block = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;

void multiply(const Csr &K, const Block &X, Block &Y) {
#pragma omp parallel for schedule(static) if (K.n > 6000)
  for (int i = 0; i < K.n; ++i) {
    double y0 = 0, y1 = 0, y2 = 0;
    for (int q = K.off[i]; q < K.off[i + 1]; ++q) {
      const double v = K.val[q];
      const double *x = X.data() + 3 * K.col[q];
      y0 += v * x[0];
      y1 += v * x[1];
      y2 += v * x[2];
    }
    Y(i, 0) = y0;
    Y(i, 1) = y1;
    Y(i, 2) = y2;
  }
}

// IC(0): K ≈ G Gᵀ with G lower triangular on K's own lower pattern. Stored
// row-wise on K's positions col < i plus the diagonal (gd). A pivot that
// would fall below 1e-3 of K's diagonal (K is SPD, but not an M-matrix where
// obtuse triangles give positive off-diagonals) is replaced by K's diagonal:
// the preconditioner stays SPD, CG stays correct, only slower.
struct IC0 {
  std::vector<double> g;   // same indexing as K.val (entries with col < row used)
  std::vector<double> gd;  // diagonal of G
  int fixed = 0;
};

void factor(const Csr &K, IC0 &ic) {
  ic.g.assign(K.val.size(), 0.0);
  ic.gd.assign(K.n, 0.0);
  ic.fixed = 0;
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
        if (ci == ck) s -= ic.g[qi++] * ic.g[qk++];
        else if (ci < ck) ++qi;
        else ++qk;
      }
      ic.g[p] = s / ic.gd[k];
    }
    double s = K.val[d];
    for (int p = b; p < d; ++p) s -= ic.g[p] * ic.g[p];
    if (!(s > 1e-3 * K.val[d])) {
      s = K.val[d];
      ++ic.fixed;
    }
    ic.gd[i] = std::sqrt(s);
  }
}

// Z = (G Gᵀ)^-1 R, three columns at once.
void precondition(const Csr &K, const IC0 &ic, const Block &R, Block &Z) {
  Z = R;
  for (int i = 0; i < K.n; ++i) {  // G y = r
    double z0 = Z(i, 0), z1 = Z(i, 1), z2 = Z(i, 2);
    for (int p = K.off[i]; p < K.diag[i]; ++p) {
      const double v = ic.g[p];
      const double *y = Z.data() + 3 * K.col[p];
      z0 -= v * y[0];
      z1 -= v * y[1];
      z2 -= v * y[2];
    }
    const double inv = 1.0 / ic.gd[i];
    Z(i, 0) = z0 * inv;
    Z(i, 1) = z1 * inv;
    Z(i, 2) = z2 * inv;
  }
  for (int i = K.n - 1; i >= 0; --i) {  // Gᵀ z = y, column-oriented on G's rows
    const double inv = 1.0 / ic.gd[i];
    const double z0 = Z(i, 0) * inv, z1 = Z(i, 1) * inv, z2 = Z(i, 2) * inv;
    Z(i, 0) = z0;
    Z(i, 1) = z1;
    Z(i, 2) = z2;
    for (int p = K.off[i]; p < K.diag[i]; ++p) {
      const double v = ic.g[p];
      double *y = Z.data() + 3 * K.col[p];
      y[0] -= v * z0;
      y[1] -= v * z1;
      y[2] -= v * z2;
    }
  }
}

// Preconditioned CG on the three columns of B from X = 0; each column stops
// when ‖r‖ ≤ tol ‖b‖ (Eigen's criterion). Returns iterations (largest over
// the columns), the largest relative residual and whether all converged.
struct PcgResult {
  int iterations = 0;
  double residual = 0;
  bool converged = true;
};

PcgResult pcg3(const Csr &K, const IC0 *ic, const Block &B, Block &X, double tol, int max_iterations) {
  PcgResult out;
  const int n = K.n;
  X.setZero(n, 3);
  Block R = B, Z(n, 3), P(n, 3), Q(n, 3);
  std::vector<double> invdiag;
  auto apply_m = [&](const Block &Rr, Block &Zz) {
    if (ic) {
      precondition(K, *ic, Rr, Zz);
    } else {
      for (int i = 0; i < n; ++i) Zz.row(i) = Rr.row(i) * invdiag[i];
    }
  };
  if (!ic) {
    invdiag.resize(n);
    for (int i = 0; i < n; ++i) invdiag[i] = 1.0 / K.val[K.diag[i]];
  }
  Eigen::Array3d bnorm2 = B.colwise().squaredNorm().transpose().array();
  Eigen::Array3d rnorm2 = bnorm2;
  Eigen::Array<bool, 3, 1> active;
  for (int a = 0; a < 3; ++a) active[a] = bnorm2[a] > 0 && rnorm2[a] > tol * tol * bnorm2[a];
  if (!active.any()) return out;
  apply_m(R, Z);
  P = Z;
  Eigen::Array3d rz = (R.array() * Z.array()).colwise().sum().transpose();
  int it = 0;
  for (; it < max_iterations && active.any(); ++it) {
    multiply(K, P, Q);
    const Eigen::Array3d pq = (P.array() * Q.array()).colwise().sum().transpose();
    Eigen::Array3d alpha = Eigen::Array3d::Zero();
    for (int a = 0; a < 3; ++a)
      if (active[a] && pq[a] > 0) alpha[a] = rz[a] / pq[a];
    for (int i = 0; i < n; ++i) {
      for (int a = 0; a < 3; ++a) {
        X(i, a) += alpha[a] * P(i, a);
        R(i, a) -= alpha[a] * Q(i, a);
      }
    }
    rnorm2 = R.colwise().squaredNorm().transpose().array();
    for (int a = 0; a < 3; ++a)
      if (active[a] && (rnorm2[a] <= tol * tol * bnorm2[a] || !(pq[a] > 0))) active[a] = false;
    if (!active.any()) {
      ++it;
      break;
    }
    apply_m(R, Z);
    const Eigen::Array3d rz_new = (R.array() * Z.array()).colwise().sum().transpose();
    Eigen::Array3d beta = Eigen::Array3d::Zero();
    for (int a = 0; a < 3; ++a)
      if (active[a]) beta[a] = rz_new[a] / rz[a];
    rz = rz_new;
    for (int i = 0; i < n; ++i)
      for (int a = 0; a < 3; ++a)
        if (active[a]) P(i, a) = Z(i, a) + beta[a] * P(i, a);
  }
  out.iterations = it;
  for (int a = 0; a < 3; ++a) {
    if (bnorm2[a] > 0) out.residual = std::max(out.residual, std::sqrt(rnorm2[a] / bnorm2[a]));
    if (active[a]) out.converged = false;
  }
  return out;
}

}  // namespace

CurvatureFlowStats mean_curvature_flow(DropMesh &mesh, double gamma, double dt, double tol, int max_iterations,
                                       bool update_velocity, double max_displacement, bool jacobi,
                                       bool non_wetting) {
  CurvatureFlowStats st;
  const int n = mesh.n_vertices();
  if (n == 0 || !(gamma * dt > 0)) return st;
  const MeshTopology &topo = mesh.topology();
  std::vector<double> lval;
  Eigen::VectorXd A;
  cotan_laplacian_values(mesh, lval, &A);
  RowMatX3d LX;
  laplacian_multiply(topo, lval, mesh.V, LX);

  // Free unknowns: attached vertices are held where the solid put them, except
  // a vertex touching the solid at a point: an attached vertex none of whose
  // neighbours is attached has no contact line for eq 2.8 to hold and no
  // patch, and holding it lets the flow pull its one-ring away from it (the
  // spike under a bead on a 180° leaf, held up by the rigid support). It moves
  // with the flow when the flow takes it off the solid, and is then detached;
  // if the flow would push it into the solid, it is held and the step solved again.
  //
  // On a non-wetting solid (θr = θa = 180°) the same holds for every contact point
  // (an attached vertex with a free neighbour): the work of adhesion γ(1 + cos θ)
  // is zero (Young–Dupré), so nothing holds the line on the solid against a flow
  // that lifts it, and a bead leaving the leaf peels its patch off ring by ring.
  // Held there, the patch stayed glued under a rebounding bead: the bottom surface
  // hovered a few µm over it, tangled (the lotus leaf's inverted patch faces) and
  // was pinched off as a sheet thinner than the mesh can resolve.
  std::vector<char> released(n, 0);
  for (int i = 0; i < n; ++i) {
    if (!mesh.attached[i]) continue;
    bool alone = true, line = false;
    for (int q = topo.ring.off[i]; q < topo.ring.off[i + 1]; ++q) {
      if (mesh.attached[topo.ring.nbr[q]]) alone = false;
      else line = true;
    }
    released[i] = alone || (non_wetting && line);
  }
  const double s = gamma * dt;
  std::vector<int> free_of(n, -1), vert;
  Csr K;
  IC0 ic;
  Block Bm, D;
  for (int attempt = 0; attempt < 2; ++attempt) {
    free_of.assign(n, -1);
    vert.clear();
    for (int i = 0; i < n; ++i)
      if (!mesh.attached[i] || released[i]) {
        free_of[i] = int(vert.size());
        vert.push_back(i);
      }
    const int nf = int(vert.size());
    st.free_vertices = nf;
    if (nf == 0) return st;
    // K = M + s L restricted to the free vertices (free_of is increasing, so rows stay sorted).
    K.n = nf;
    K.off.assign(nf + 1, 0);
    K.diag.assign(nf, 0);
    K.col.clear();
    K.val.clear();
    K.col.reserve(topo.lap_col.size());
    K.val.reserve(topo.lap_col.size());
    for (int r = 0; r < nf; ++r) {
      const int i = vert[r];
      K.off[r] = int(K.col.size());
      for (int q = topo.lap_off[i]; q < topo.lap_off[i + 1]; ++q) {
        const int c = free_of[topo.lap_col[q]];
        if (c < 0) continue;
        if (c == r) K.diag[r] = int(K.col.size());
        K.col.push_back(c);
        K.val.push_back(s * lval[q] + (c == r ? std::max(A[i], 1e-300) : 0.0));
      }
    }
    K.off[nf] = int(K.col.size());
    Bm.resize(nf, 3);
    for (int r = 0; r < nf; ++r) Bm.row(r) = -s * LX.row(vert[r]);
    if (!jacobi) factor(K, ic);
    const PcgResult res = pcg3(K, jacobi ? nullptr : &ic, Bm, D, tol, max_iterations);
    st.iterations = res.iterations;
    st.residual = res.residual;
    st.converged = res.converged;
    if (!D.allFinite()) {  // never write NaN into the mesh: leave it unmoved
      st.converged = false;
      return st;
    }
    bool pushed_in = false;
    for (int r = 0; r < nf; ++r) {
      const int i = vert[r];
      if (released[i] && D.row(r).dot(mesh.solid_normal.row(i)) < 0) {
        released[i] = 0;
        pushed_in = true;
      }
    }
    if (pushed_in && attempt == 0) continue;  // solve again with those held
    for (int r = 0; r < nf; ++r) {
      const int i = vert[r];
      // A sliver's clamped cotangents can make one vertex's solution jump; one
      // bad step must not throw it out of the drop with the velocity D/dt.
      if (max_displacement > 0) {
        const double l = D.row(r).norm();
        if (l > max_displacement) {
          D.row(r) *= max_displacement / l;
          ++st.capped;
        }
      }
      if (released[i]) {
        if (D.row(r).dot(mesh.solid_normal.row(i)) < 0) continue;  // (second solve) held after all
        mesh.attached[i] = 0;
        ++st.released;
      }
      mesh.V.row(i) += D.row(r);
      if (update_velocity) mesh.vel.row(i) += D.row(r) / dt;
    }
    break;
  }
  return st;
}

}  // namespace drops
