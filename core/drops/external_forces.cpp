// External forces on the drop mesh (thesis §2.3.1): gravity, solid contact
// with the inelastic update (eq 2.1), friction (eq 2.2), viscous damping (eq 2.3).
#include <algorithm>
#include <cmath>
#include <vector>

#include "drops/external_forces.h"

namespace drops {

using Eigen::Vector3d;

void gravity_step(DropMesh &mesh, const Vector3d &g, double dt) {
  for (Eigen::Index i = 0; i < mesh.V.rows(); ++i) {
    mesh.vel.row(i) += g.transpose() * dt;
    mesh.V.row(i) += mesh.vel.row(i) * dt;
  }
}

SolidContactStats solid_contact(DropMesh &mesh, const DropSolids &solids, double dt, double friction, double tol) {
  SolidContactStats st;
  const int n = mesh.n_vertices();
  const std::vector<char> before = mesh.attached;  // attached in the last step
  std::fill(mesh.attached.begin(), mesh.attached.end(), 0);
  if (solids.empty()) return st;
  const double eps = std::max(0.0, friction) * dt;
  // Pass 1: which vertices touch a solid, and where (no state changed yet).
  std::vector<char> hit(n, 0);
  std::vector<SolidContact> C(n);
  // Threads only for mesh solids (BVH queries); plane and box tests are too
  // cheap to pay for a parallel region, which on a busy 2-core machine costs
  // more than the loop itself.
#pragma omp parallel if (!solids.meshes.empty() && n > 2000)
  {
    std::vector<int> hint(solids.meshes.size(), -1);
#pragma omp for schedule(static)
    for (int i = 0; i < n; ++i) hit[i] = solids.contact(Vector3d(mesh.V.row(i)), tol, C[i], hint.data()) ? 1 : 0;
  }
  // Pass 2: a newly landing vertex may not close a patch face that faces out
  // of the solid (see drops/external_forces.h). Rejections only shrink the set of
  // patch faces, so a few sweeps settle it.
  std::vector<char> held(n, 0);
  std::vector<double> lift(n, 0.0);
  for (int sweep = 0; sweep < 4; ++sweep) {
    bool changed = false;
    for (Eigen::Index f = 0; f < mesh.F.rows(); ++f) {
      const int a = mesh.F(f, 0), b = mesh.F(f, 1), c = mesh.F(f, 2);
      if (!(hit[a] && hit[b] && hit[c])) continue;
      if (before[a] && before[b] && before[c]) continue;  // the patch's own (fold repair's) business
      const Vector3d nf = (C[b].point - C[a].point).cross(C[c].point - C[a].point);
      const Vector3d ns = C[a].normal + C[b].normal + C[c].normal;
      if (!(nf.dot(ns) > 0)) continue;
      const double e = ((C[b].point - C[a].point).norm() + (C[c].point - C[b].point).norm() +
                        (C[a].point - C[c].point).norm()) / 3.0;
      for (int v : {a, b, c})
        if (!before[v]) {
          hit[v] = 0;
          held[v] = 1;
          lift[v] = std::max(lift[v], 0.1 * e);
          changed = true;
        }
    }
    if (!changed) break;
  }
  for (int i = 0; i < n; ++i) {
    if (held[i] && !hit[i]) {
      const SolidContact &c = C[i];
      mesh.V.row(i) = c.point + lift[i] * c.normal;
      const Vector3d v = mesh.vel.row(i);
      const double vn = (v - c.velocity).dot(c.normal);
      if (vn < 0) mesh.vel.row(i) = v - vn * c.normal;
      ++st.film_held;
      continue;
    }
    if (!hit[i]) continue;
    const SolidContact &c = C[i];
    const Vector3d v_old = mesh.vel.row(i);
    // eq 2.1: relative normal velocity removed (completely inelastic),
    // tangential relative velocity kept.
    Vector3d v = v_old - ((v_old - c.velocity).dot(c.normal)) * c.normal;
    // eq 2.2 on the velocity relative to the solid.
    const Vector3d w = v - c.velocity;
    const double wn = w.norm();
    const Vector3d v_f = wn <= eps ? c.velocity : Vector3d(v - eps * w / wn);
    mesh.V.row(i) = c.point + (v_f - v) * dt;
    mesh.vel.row(i) = v_f;
    mesh.attached[i] = 1;
    mesh.solid_normal.row(i) = c.normal;
    mesh.solid_velocity.row(i) = c.velocity;
    ++st.attached;
  }
  return st;
}

double viscous_damping(DropMesh &mesh, double dt, double mu, double eta) {
  const int n = mesh.n_vertices();
  RowMatX3d lap = RowMatX3d::Zero(n, 3);
  double eta_used = std::max(0.0, eta);
  if (eta_used > 0 && n > 0) {
    std::vector<double> lval;
    Eigen::VectorXd A;
    cotan_laplacian_values(mesh, lval, &A);
    // Explicit diffusion is stable for η dt / h² below about 1/4; h² ~ A_i.
    const double a_min = std::max(A.minCoeff(), 1e-300);
    eta_used = std::min(eta_used, 0.25 * a_min / dt);
    RowMatX3d Lv;
    laplacian_multiply(mesh.topology(), lval, mesh.vel, Lv);
    lap = -(A.cwiseMax(1e-300).cwiseInverse().asDiagonal() * Lv);
  }
  const double keep = std::max(0.0, 1.0 - mu * dt);
  for (int i = 0; i < n; ++i) {
    const Vector3d v_old = mesh.vel.row(i);
    Vector3d v = keep * v_old + eta_used * dt * Vector3d(lap.row(i));
    if (mesh.attached[i]) {
      const Vector3d ns = mesh.solid_normal.row(i), vs = mesh.solid_velocity.row(i);
      v -= ((v - vs).dot(ns)) * ns;  // stays on the solid
    }
    mesh.vel.row(i) = v;
    mesh.V.row(i) += (v - v_old) * dt;
  }
  return eta_used;
}

double rigid_support(DropMesh &mesh, double dt) {
  const int n = mesh.n_vertices(), k = mesh.n_drops;
  std::vector<Vector3d> vbar(k, Vector3d::Zero()), nbar(k, Vector3d::Zero());
  std::vector<int> cnt(k, 0);
  for (int i = 0; i < n; ++i) {
    const int d = mesh.drop_of_vertex[i];
    if (d < 0) continue;
    // The mean is over the free vertices: they are what the solid has to hold up
    // (the attached ones already had their normal velocity removed by eq 2.1).
    if (mesh.attached[i]) {
      nbar[d] += Vector3d(mesh.solid_normal.row(i));
    } else {
      vbar[d] += Vector3d(mesh.vel.row(i));
      ++cnt[d];
    }
  }
  std::vector<Vector3d> dv(k, Vector3d::Zero());
  double worst = 0;
  for (int d = 0; d < k; ++d) {
    const double l = nbar[d].norm();
    if (!(l > 0) || cnt[d] == 0) continue;
    const Vector3d nb = nbar[d] / l, vb = vbar[d] / cnt[d];
    const double vn = vb.dot(nb);
    if (vn < 0) dv[d] = -vn * nb;
    worst = std::max(worst, -vn);
  }
  for (int i = 0; i < n; ++i) {
    const int d = mesh.drop_of_vertex[i];
    if (d < 0 || mesh.attached[i]) continue;
    mesh.vel.row(i) += dv[d];
    mesh.V.row(i) += dv[d] * dt;
  }
  return worst;
}

}  // namespace drops
