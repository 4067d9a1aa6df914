// Solids for the drop method: planes, boxes, triangle meshes (drops/solids.h).
#include "drops/solids.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "drops/drop_mesh.h"

namespace drops {

using Eigen::Vector3d;

bool DropSolids::contact(const Vector3d &x, double tol, SolidContact &out, int *hint) const {
  bool found = false;
  auto take = [&](const SolidContact &c) {
    if (!found || c.distance < out.distance) {
      out = c;
      found = true;
    }
  };
  for (const Plane &p : planes) {
    const double d = (x - p.point).dot(p.normal);
    if (d < tol) take({d, x - d * p.normal, p.normal, p.velocity});
  }
  for (const Box &b : boxes) {
    const Vector3d c = 0.5 * (b.lo + b.hi), half = 0.5 * (b.hi - b.lo);
    const Vector3d q = (x - c).cwiseAbs() - half;
    const double outside = q.cwiseMax(0.0).norm();
    if (outside >= tol) continue;
    SolidContact s;
    s.velocity = b.velocity;
    if (outside > 0) {
      // Just outside: stay put; the normal points from the box to x.
      const Vector3d cl = x.cwiseMax(b.lo).cwiseMin(b.hi);
      s.distance = outside;
      s.point = x;
      s.normal = (x - cl) / outside;
    } else {
      // Inside: leave through the nearest face (largest q, i.e. least negative).
      int a;
      s.distance = q.maxCoeff(&a);
      s.normal = Vector3d::Zero();
      s.normal[a] = x[a] >= c[a] ? 1.0 : -1.0;
      s.point = x;
      s.point[a] = x[a] >= c[a] ? b.hi[a] : b.lo[a];
    }
    take(s);
  }
  for (size_t k = 0; k < meshes.size(); ++k) {
    const Mesh &m = meshes[k];
    geometry::MeshBVH::Hit hit;
    // Only faces within tol of the surface or inside matter: an unbounded
    // query is needed for the sign, so the bound stays infinite.
    const double d = m.bvh->signed_distance(x, &hit, hint ? hint[k] : -1);
    if (hint) hint[k] = hit.face;
    if (hit.face < 0 || d >= tol) continue;
    Vector3d n = m.bvh->pseudonormal(hit);
    const double l = n.norm();
    n = l > 0 ? Vector3d(n / l) : Vector3d(0, 0, 1);
    take({d, d < 0 ? hit.point : x, n, m.velocity});
  }
  for (const Blade &b : blades) {
    SolidContact s;
    s.distance = b.signed_distance(x, s.point, s.normal);
    if (s.distance >= tol) continue;
    if (s.distance >= 0) s.point = x;  // just outside: stay put (as for the other solids)
    s.velocity = b.velocity;
    take(s);
  }
  return found;
}

Eigen::VectorXd DropSolids::signed_distances(const double *P, size_t k) const {
  Eigen::VectorXd d(k);
  for (size_t i = 0; i < k; ++i) {
    SolidContact c;
    Vector3d x(P[3 * i], P[3 * i + 1], P[3 * i + 2]);
    d[i] = contact(x, std::numeric_limits<double>::infinity(), c) ? c.distance : std::numeric_limits<double>::infinity();
  }
  return d;
}

double DropSolids::Blade::signed_distance(const Vector3d &x, Vector3d &point, Vector3d &normal) const {
  const Vector3d local = axes.transpose() * (x - center);
  const Vector3d q = local.cwiseAbs() - half;
  const Vector3d qo = q.cwiseMax(0.0);
  const double outside = qo.norm();
  double d;
  if (outside > 0) {
    // Outside the core box: the normal points from the box's closest point to x.
    Vector3d g;
    for (int a = 0; a < 3; ++a) g[a] = local[a] >= 0 ? qo[a] : -qo[a];
    normal = axes * (g / outside);
    d = outside - rounding;
  } else {
    // Inside the core box: leave through the nearest face.
    int a;
    const double qa = q.maxCoeff(&a);
    normal = axes.col(a) * (local[a] >= 0 ? 1.0 : -1.0);
    d = qa - rounding;
  }
  point = x - d * normal;
  return d;
}

double DropSolids::move_blade(int k, const Vector3d &target, double dt, double max_step) {
  if (k < 0 || k >= (int)blades.size()) throw std::out_of_range("move_blade: no blade " + std::to_string(k));
  if (!(dt > 0) || !std::isfinite(dt)) throw std::invalid_argument("move_blade: dt must be > 0");
  if (!target.allFinite()) throw std::invalid_argument("move_blade: non-finite target");
  Blade &b = blades[k];
  const Vector3d delta = target - b.center;
  const double len = delta.norm();
  const double s = (max_step > 0 && len > max_step) ? max_step / len : 1.0;
  b.center += s * delta;
  b.velocity = s * delta / dt;
  return s;
}

int blade_push(DropMesh &mesh, const DropSolids &solids, int k, double dt, double tol) {
  if (k < 0 || k >= (int)solids.blades.size()) throw std::out_of_range("blade_push: no blade " + std::to_string(k));
  const DropSolids::Blade &b = solids.blades[k];
  const int n = mesh.n_vertices(), nd = mesh.n_drops;
  std::vector<Vector3d> nsum(nd, Vector3d::Zero()), vsum(nd, Vector3d::Zero());
  std::vector<int> touching(nd, 0), count(nd, 0);
  for (int i = 0; i < n; ++i) {
    const int d = mesh.drop_of_vertex[i];
    if (d < 0) continue;
    vsum[d] += Vector3d(mesh.vel.row(i));
    ++count[d];
    Vector3d p, nrm;
    if (b.signed_distance(mesh.V.row(i).transpose(), p, nrm) < tol) {
      nsum[d] += nrm;
      ++touching[d];
    }
  }
  std::vector<Vector3d> dv(nd, Vector3d::Zero());
  int pushed = 0;
  for (int d = 0; d < nd; ++d) {
    const double l = nsum[d].norm();
    if (touching[d] == 0 || !(l > 0)) continue;
    const Vector3d nb = nsum[d] / l;
    const double lack = (b.velocity - vsum[d] / count[d]).dot(nb);
    if (lack > 0) {
      dv[d] = lack * nb;
      ++pushed;
    }
  }
  if (pushed)
    for (int i = 0; i < n; ++i) {
      const int d = mesh.drop_of_vertex[i];
      if (d >= 0) mesh.V.row(i) += dt * dv[d].transpose();
    }
  return pushed;
}

}  // namespace drops
