// Volume correction around the drops' rigid velocity (thesis §2.3.4, eq 2.9-2.11).
#include <algorithm>
#include <cmath>
#include <vector>

#include <Eigen/Dense>

#include "drops/volume_correction.h"

namespace drops {

using Eigen::Matrix3d;
using Eigen::Vector3d;

namespace {

// The rigid velocity of each drop (translation vlin about the area centroid
// c, rotation omega), recorded in mesh.rigid_linear/rigid_angular: area-
// weighted linear momentum and angular momentum about the centroid,
// ω = I^-1 L (surface-point inertia).
void rigid_velocity(DropMesh &mesh, const Eigen::VectorXd &A, std::vector<Vector3d> &c, std::vector<Vector3d> &vlin,
                    std::vector<Vector3d> &omega) {
  const int n = mesh.n_vertices(), k = mesh.n_drops;
  std::vector<double> w(k, 0.0);
  c.assign(k, Vector3d::Zero());
  vlin.assign(k, Vector3d::Zero());
  std::vector<Vector3d> L(k, Vector3d::Zero());
  std::vector<Matrix3d> I(k, Matrix3d::Zero());
  for (int i = 0; i < n; ++i) {
    const int d = mesh.drop_of_vertex[i];
    if (d < 0) continue;
    w[d] += A[i];
    c[d] += A[i] * Vector3d(mesh.V.row(i));
    vlin[d] += A[i] * Vector3d(mesh.vel.row(i));
  }
  for (int d = 0; d < k; ++d)
    if (w[d] > 0) {
      c[d] /= w[d];
      vlin[d] /= w[d];
    }
  for (int i = 0; i < n; ++i) {
    const int d = mesh.drop_of_vertex[i];
    if (d < 0) continue;
    const Vector3d r = Vector3d(mesh.V.row(i)) - c[d];
    L[d] += A[i] * r.cross(Vector3d(mesh.vel.row(i)) - vlin[d]);
    I[d] += A[i] * (r.squaredNorm() * Matrix3d::Identity() - r * r.transpose());
  }
  omega.assign(k, Vector3d::Zero());
  for (int d = 0; d < k; ++d) {
    // Pseudo-inverse of the inertia: a degenerate (flat or needle-like, few-vertex)
    // drop, such as a sliver a pinch-off leaves, has a nearly singular inertia
    // about some axis, and a plain solve spun it up to absurd rates there; no
    // rotation is taken about axes with less than 1e-3 of the largest inertia.
    if (I[d].norm() > 0) {
      Eigen::SelfAdjointEigenSolver<Matrix3d> es(I[d]);
      const Vector3d ev = es.eigenvalues();
      const double cut = 1e-3 * ev.cwiseAbs().maxCoeff();
      Vector3d cl = es.eigenvectors().transpose() * L[d];
      for (int q = 0; q < 3; ++q) cl[q] = ev[q] > cut ? cl[q] / ev[q] : 0.0;
      omega[d] = es.eigenvectors() * cl;
    }
    if (!omega[d].allFinite()) omega[d].setZero();
    mesh.rigid_linear.row(d) = vlin[d];
    mesh.rigid_angular.row(d) = omega[d];
  }
}

// eq 2.9: normal rate a_i = u_i·n_i; eq 2.10: its mixed-area weighted mean
// over the closed one-ring of free vertices; eq 2.11: u_i -= ā_i n_i.
void local_correction(DropMesh &mesh, const Eigen::VectorXd &A, const RowMatX3d &N, double dt, RowMatX3d &U) {
  const int n = mesh.n_vertices();
  const OneRing &ring = mesh.topology().ring;
  Eigen::VectorXd a(n);
  for (int i = 0; i < n; ++i) a[i] = mesh.attached[i] ? 0.0 : U.row(i).dot(N.row(i));
#pragma omp parallel for schedule(static)
  for (int i = 0; i < n; ++i) {
    if (mesh.attached[i] || mesh.drop_of_vertex[i] < 0) continue;
    double num = A[i] * a[i], den = A[i];
    for (int q = ring.off[i]; q < ring.off[i + 1]; ++q) {
      const int j = ring.nbr[q];
      if (mesh.attached[j]) continue;
      num += A[j] * a[j];
      den += A[j];
    }
    const double abar = den > 0 ? num / den : 0.0;
    const Vector3d du = -abar * Vector3d(N.row(i));
    U.row(i) += du;
    mesh.V.row(i) += du * dt;
  }
}

// d = ΔV/A against the recorded rest volume (no accumulated error) along the
// normals of the free vertices, vol: the drops' volumes now.
void global_correction(DropMesh &mesh, const Eigen::VectorXd &A, const RowMatX3d &N, double dt,
                       const std::vector<double> &vol, RowMatX3d &U, VolumeStats &st) {
  const int n = mesh.n_vertices(), k = mesh.n_drops;
  std::vector<double> area(k, 0.0);
  for (int i = 0; i < n; ++i)
    if (!mesh.attached[i] && mesh.drop_of_vertex[i] >= 0) area[mesh.drop_of_vertex[i]] += A[i];
  std::vector<double> dist(k, 0.0);
  for (int d = 0; d < k; ++d) {
    dist[d] = area[d] > 0 ? (mesh.rest_volume[d] - vol[d]) / area[d] : 0.0;
    // A step never moves the surface by more than 25 % of the drop's size
    // (sqrt of its area): a drop whose volume collapsed in one step (a bad
    // cut) is brought back over several steps instead of exploding.
    const double cap = 0.25 * std::sqrt(std::max(area[d], 0.0));
    if (std::abs(dist[d]) > cap) {
      dist[d] = std::copysign(cap, dist[d]);
      ++st.capped;
    }
    st.max_global_step = std::max(st.max_global_step, std::abs(dist[d]));
  }
  for (int i = 0; i < n; ++i) {
    const int d = mesh.drop_of_vertex[i];
    if (d < 0 || mesh.attached[i]) continue;
    // u += (d/dt) n as well: the velocity field that caused the loss is made
    // volume-neutral, otherwise the shrinking rate of the curvature flow
    // would accumulate in v step after step (§2.3.4 last paragraph: the
    // corrected field "keeps the volume").
    mesh.V.row(i) += dist[d] * N.row(i);
    U.row(i) += (dist[d] / dt) * N.row(i);
  }
}

}  // namespace

VolumeStats volume_correction(DropMesh &mesh, double dt, bool local, bool global) {
  VolumeStats st;
  const int n = mesh.n_vertices();
  st.volume_before = drop_volumes(mesh);
  const Eigen::VectorXd A = mixed_areas(mesh.V, mesh.F);
  const RowMatX3d N = vertex_normals(mesh.V, mesh.F);
  std::vector<Vector3d> c, vlin, omega;
  rigid_velocity(mesh, A, c, vlin, omega);
  RowMatX3d U(n, 3), R(n, 3);
  for (int i = 0; i < n; ++i) {
    const int d = mesh.drop_of_vertex[i];
    R.row(i) = d < 0 ? Vector3d::Zero() : Vector3d(vlin[d] + omega[d].cross(Vector3d(mesh.V.row(i)) - c[d]));
    U.row(i) = mesh.vel.row(i) - R.row(i);
  }
  if (local) local_correction(mesh, A, N, dt, U);
  if (global) global_correction(mesh, A, N, dt, local ? drop_volumes(mesh) : st.volume_before, U, st);
  mesh.vel = U + R;
  st.volume_after = drop_volumes(mesh);
  return st;
}

}  // namespace drops
