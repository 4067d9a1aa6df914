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
#include "solvers/incomplete_cholesky.h"
#include "solvers/preconditioned_cg.h"
#include "solvers/sparse_csr.h"

namespace drops {

namespace {

using Block = solvers::Block<3>;
using solvers::CsrMatrix;

// CG on the three columns of B from X = 0 with IC(0) (or, with jacobi, the
// diagonal) as the preconditioner; each column stops when ‖r‖ ≤ tol ‖b‖
// (Eigen's criterion).
solvers::PcgResult solve_flow_system(const CsrMatrix &K, bool jacobi, const Block &B, Block &X, double tol,
                                     int max_iterations) {
  solvers::PcgOptions opt;  // the drops' conventions (see solvers/preconditioned_cg.h)
  opt.tolerance = tol;
  opt.max_iterations = max_iterations;
  auto product = [&](const Block &P, Block &Q) { solvers::multiply<3>(K, P, Q); };
  if (jacobi) {
    std::vector<double> invdiag(K.n);
    for (int i = 0; i < K.n; ++i) invdiag[i] = 1.0 / K.val[K.diag[i]];
    auto diagonal = [&](const Block &R, Block &Z) {
      for (int i = 0; i < K.n; ++i) Z.row(i) = R.row(i) * invdiag[i];
    };
    return solvers::preconditioned_cg<3>(product, diagonal, B, X, opt);
  }
  solvers::IncompleteCholesky0 ic;
  ic.factor(K);
  auto incomplete_cholesky = [&](const Block &R, Block &Z) { ic.apply(K, R, Z); };
  return solvers::preconditioned_cg<3>(product, incomplete_cholesky, B, X, opt);
}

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
std::vector<char> released_contacts(const DropMesh &mesh, const MeshTopology &topo, bool non_wetting) {
  const int n = mesh.n_vertices();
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
  return released;
}

// K = M + s L restricted to the free vertices vert (free_of: vertex -> row,
// increasing, so rows stay sorted), on the Laplacian's cached pattern.
void assemble_flow_matrix(const MeshTopology &topo, const std::vector<double> &lval, const Eigen::VectorXd &A,
                          double s, const std::vector<int> &vert, const std::vector<int> &free_of, CsrMatrix &K) {
  const int nf = int(vert.size());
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
}

// X += D (capped at max_displacement per vertex), v += D/dt; released point
// contacts the flow takes off the solid are detached.
void apply_flow(DropMesh &mesh, const std::vector<int> &vert, const std::vector<char> &released, Block &D, double dt,
                bool update_velocity, double max_displacement, CurvatureFlowStats &st) {
  for (int r = 0; r < int(vert.size()); ++r) {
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
  std::vector<char> released = released_contacts(mesh, topo, non_wetting);
  const double s = gamma * dt;
  std::vector<int> free_of(n, -1), vert;
  CsrMatrix K;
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
    assemble_flow_matrix(topo, lval, A, s, vert, free_of, K);
    Bm.resize(nf, 3);
    for (int r = 0; r < nf; ++r) Bm.row(r) = -s * LX.row(vert[r]);
    const solvers::PcgResult res = solve_flow_system(K, jacobi, Bm, D, tol, max_iterations);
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
    apply_flow(mesh, vert, released, D, dt, update_velocity, max_displacement, st);
    break;
  }
  return st;
}

}  // namespace drops
