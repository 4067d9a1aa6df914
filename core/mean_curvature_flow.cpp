// Implicit mean-curvature flow = surface tension (thesis §2.3.2, eq 2.4-2.7).
//
// Desbrun et al.'s semi-implicit step (I + γ dt M^-1 L) X_new = X_old (eq 2.5),
// multiplied by M to make it symmetric positive definite, and written for the
// displacement D = X_new - X_old:
//     (M + γ dt L) D = -γ dt L X_old
// M: lumped mixed-area mass matrix, L: cotangent Laplacian (eq 2.6-2.7), both
// evaluated on X_old. Solved by CG with an incomplete-Cholesky preconditioner
// as in the thesis, one solve per coordinate, warm-started from zero motion.
#include <algorithm>
#include <cmath>
#include <vector>
#include <stdexcept>
#include <string>

#include <Eigen/IterativeLinearSolvers>
#include <nanobind/stl/string.h>

#include "bindings.h"
#include "drop_operators.h"

namespace drops {

CurvatureFlowStats mean_curvature_flow(DropMesh &mesh, double gamma, double dt, double tol, int max_iterations,
                                       bool update_velocity, double max_displacement, bool jacobi) {
  CurvatureFlowStats st;
  const int n = mesh.n_vertices();
  if (n == 0 || !(gamma * dt > 0)) return st;
  const SpMat L = cotan_laplacian(mesh.V, mesh.F);
  const Eigen::VectorXd A = mixed_areas(mesh.V, mesh.F);

  // Free unknowns: attached vertices are held where the solid put them, except
  // a vertex touching the solid at a point: an attached vertex none of whose
  // neighbours is attached has no contact line for eq 2.8 to hold and no
  // patch, and holding it lets the flow pull its one-ring away from it (the
  // spike under a bead on a 180° leaf, held up by the rigid support). It moves
  // with the flow when the flow takes it off the solid, and is then detached;
  // if the flow would push it into the solid, it is held and the step solved again.
  std::vector<char> released(n, 0);
  for (int i = 0; i < n; ++i) {
    if (!mesh.attached[i]) continue;
    bool alone = true;
    for (SpMat::InnerIterator it(L, i); it; ++it)
      if (it.row() != i && mesh.attached[it.row()]) {
        alone = false;
        break;
      }
    released[i] = alone;
  }
  for (int attempt = 0; attempt < 2; ++attempt) {
  std::vector<int> free_of(n, -1), vert;
  vert.reserve(n);
  for (int i = 0; i < n; ++i)
    if (!mesh.attached[i] || released[i]) {
      free_of[i] = int(vert.size());
      vert.push_back(i);
    }
  const int nf = int(vert.size());
  st.free_vertices = nf;
  if (nf == 0) return st;

  const double s = gamma * dt;
  // K = M + s L restricted to the free vertices, both triangles, built by
  // filtering L's columns (free_of is increasing, so rows stay sorted).
  SpMat K(nf, nf);
  K.resizeNonZeros(L.nonZeros());
  {
    int *outer = K.outerIndexPtr(), *inner = K.innerIndexPtr();
    double *val = K.valuePtr();
    int p = 0;
    for (int c = 0; c < nf; ++c) {
      outer[c] = p;
      const int j = vert[c];
      for (SpMat::InnerIterator it(L, j); it; ++it) {
        const int r = free_of[it.row()];
        if (r < 0) continue;
        inner[p] = r;
        val[p] = s * it.value() + (r == c ? std::max(A[j], 1e-300) : 0.0);
        ++p;
      }
    }
    outer[nf] = p;
    K.resizeNonZeros(p);
  }

  const RowMatX3d LX = L * mesh.V;
  // Lower|Upper: K is stored whole, so CG uses the plain product (Eigen's own
  // threading is off, EIGEN_DONT_PARALLELIZE; it made a 10k-vertex step 20x
  // slower on a busy 2-core machine). The incomplete Cholesky reads the lower
  // triangle. Natural ordering: the mesh's vertex order is already local, and
  // AMD cost more per step than it saved in CG iterations.
  Eigen::MatrixX3d D(nf, 3);
  auto solve_all = [&](auto &cg) {
    cg.setTolerance(tol);
    cg.setMaxIterations(max_iterations);
    cg.compute(K);
    if (cg.info() != Eigen::Success) return false;
    for (int a = 0; a < 3; ++a) {
      Eigen::VectorXd b(nf);
      for (int r = 0; r < nf; ++r) b[r] = -s * LX(vert[r], a);
      Eigen::VectorXd x = Eigen::VectorXd::Zero(nf);
      x = cg.solveWithGuess(b, x);
      st.iterations = std::max(st.iterations, int(cg.iterations()));
      st.residual = std::max(st.residual, cg.error());
      if (cg.info() != Eigen::Success) st.converged = false;
      D.col(a) = x;
    }
    return true;
  };
  bool ok;
  if (jacobi) {
    // Option, not the thesis: the diagonal preconditioner. With γ dt of the
    // order of the squared edge length K is strongly diagonally dominant and
    // the incomplete factorisation each step costs more than it saves.
    Eigen::ConjugateGradient<SpMat, Eigen::Lower | Eigen::Upper, Eigen::DiagonalPreconditioner<double>> cg;
    ok = solve_all(cg);
  } else {
    // Lower|Upper: K is stored whole, so CG uses the plain product (Eigen's own
    // threading is off, EIGEN_DONT_PARALLELIZE; it made a 10k-vertex step 20x
    // slower on a busy 2-core machine). The incomplete Cholesky reads the lower
    // triangle. Natural ordering: the mesh's vertex order is already local, and
    // AMD cost more per step than it saved in CG iterations.
    Eigen::ConjugateGradient<SpMat, Eigen::Lower | Eigen::Upper,
                             Eigen::IncompleteCholesky<double, Eigen::Lower, Eigen::NaturalOrdering<int>>>
        cg;
    ok = solve_all(cg);
  }
  if (!ok) {
    st.converged = false;
    return st;
  }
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
  if (pushed_in && attempt == 0) continue;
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
      if (D.row(r).dot(mesh.solid_normal.row(i)) < 0) continue;  // second solve: keep it held
      mesh.attached[i] = 0;
      ++st.released;
    }
    mesh.V.row(i) += D.row(r);
    if (update_velocity) mesh.vel.row(i) += D.row(r) / dt;
  }
  return st;
  }
  return st;
}

}  // namespace drops

void bind_mean_curvature_flow(nb::module_ &m) {
  using namespace drops;
  m.def(
      "drop_mean_curvature_flow",
      [](DropMesh &mesh, double gamma, double dt, double tol, int max_iterations, bool update_velocity,
         double max_displacement, const std::string &preconditioner) {
        if (preconditioner != "ic" && preconditioner != "jacobi")
          throw std::invalid_argument("preconditioner: 'ic' (incomplete Cholesky, the thesis) or 'jacobi'");
        CurvatureFlowStats st;
        {
          nb::gil_scoped_release r;
          st = mean_curvature_flow(mesh, gamma, dt, tol, max_iterations, update_velocity, max_displacement,
                                   preconditioner == "jacobi");
        }
        nb::dict d;
        d["iterations"] = st.iterations;
        d["residual"] = st.residual;
        d["converged"] = st.converged;
        d["free_vertices"] = st.free_vertices;
        d["capped"] = st.capped;
        d["released"] = st.released;
        return d;
      },
      nb::arg("mesh"), nb::arg("gamma"), nb::arg("dt"), nb::arg("tol") = 1e-8, nb::arg("max_iterations") = 200,
      nb::arg("update_velocity") = true, nb::arg("max_displacement") = 0.0, nb::arg("preconditioner") = "ic",
      "§2.3.2 eq 2.5: (M + gamma dt L) D = -gamma dt L X, IC-preconditioned CG, attached vertices\n"
      "held; X += D, v += D/dt if update_velocity; |D| per vertex capped at max_displacement (> 0). gamma [mm²/s]: a sphere follows r² = r0² - 4 gamma t.\n"
      "An attached vertex with no attached neighbour (a point contact) moves with the flow when it takes\n"
      "it off the solid and is detached. Returns {iterations, residual, converged, free_vertices, capped,\n"
      "released}.");
}
