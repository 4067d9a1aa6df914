// First ray hit on the AABB tree (closest_point_bvh.h, MeshBVH::first_ray_hit).
// The undercut map casts one vertical ray per mold sample point: a hit above
// it means mold overhangs the point and a sheet coming down cannot touch it.
#include <algorithm>
#include <cmath>
#include <limits>

#include "geometry/closest_point_bvh.h"

namespace geometry {

using Eigen::Vector3d;

namespace {

// Slab test: the ray's parameter interval inside the box, clipped to
// [t0, t1]; false when empty. inv = 1/dir per axis (inf for a zero
// component, which IEEE arithmetic turns into the right slab limits).
inline bool ray_box(const Vector3d &o, const Vector3d &inv, const Vector3d &lo, const Vector3d &hi, double t0,
                    double t1) {
  for (int a = 0; a < 3; ++a) {
    double ta = (lo[a] - o[a]) * inv[a], tb = (hi[a] - o[a]) * inv[a];
    if (ta > tb) std::swap(ta, tb);
    // a NaN (0 * inf: origin on the slab plane, ray parallel) leaves the bound as is
    if (ta > t0) t0 = ta;
    if (tb < t1) t1 = tb;
    if (t0 > t1) return false;
  }
  return true;
}

// Möller–Trumbore, two-sided: the ray parameter of the crossing or +inf.
inline double ray_triangle(const Vector3d &o, const Vector3d &d, const Vector3d &a, const Vector3d &b,
                           const Vector3d &c) {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  const Vector3d e1 = b - a, e2 = c - a;
  const Vector3d pv = d.cross(e2);
  const double det = e1.dot(pv);
  // relative test: a face seen edge-on (a vertical wall for a vertical ray) is not hit
  if (std::abs(det) <= 1e-12 * e1.norm() * e2.norm() * d.norm()) return kInf;
  const double inv = 1.0 / det;
  const Vector3d tv = o - a;
  const double u = tv.dot(pv) * inv;
  if (u < 0.0 || u > 1.0) return kInf;
  const Vector3d qv = tv.cross(e1);
  const double v = d.dot(qv) * inv;
  if (v < 0.0 || u + v > 1.0) return kInf;
  return e2.dot(qv) * inv;
}

}  // namespace

double MeshBVH::first_ray_hit(const Vector3d &origin, const Vector3d &dir, double t_min, double t_max, int &face,
                              int skip_face) const {
  face = -1;
  double best = t_max;
  if (nodes_.empty() || !origin.allFinite() || !dir.allFinite() || !(dir.squaredNorm() > 0)) {
    return std::numeric_limits<double>::infinity();
  }
  const Vector3d inv(1.0 / dir[0], 1.0 / dir[1], 1.0 / dir[2]);
  int stack[128];
  int top = 0;
  stack[top++] = 0;
  while (top > 0) {
    const Node &nd = nodes_[stack[--top]];
    if (!ray_box(origin, inv, nd.lo, nd.hi, t_min, best)) continue;
    if (nd.count > 0) {
      for (int i = nd.first; i < nd.first + nd.count; ++i) {
        const Tri &t = tris_[i];
        if (t.face == skip_face) continue;
        const double th = ray_triangle(origin, dir, t.a, t.b, t.c);
        // ties to the smaller face index: the answer does not depend on traversal order
        if (th > t_min && (th < best || (th == best && face >= 0 && t.face < face))) {
          best = th;
          face = t.face;
        }
      }
    } else {
      stack[top++] = nd.first;
      stack[top++] = int(&nd - nodes_.data()) + 1;
    }
  }
  return face >= 0 ? best : std::numeric_limits<double>::infinity();
}

void first_ray_hits(const MeshBVH &bvh, const Eigen::Ref<const MeshBVH::RowMatX3d> &O,
                    const Eigen::Ref<const MeshBVH::RowMatX3d> &D, double t_min, double t_max, Eigen::VectorXd &t,
                    Eigen::VectorXi &face) {
  const Eigen::Index k = O.rows();
  t.resize(k);
  face.resize(k);
#pragma omp parallel for schedule(dynamic, 256)
  for (Eigen::Index i = 0; i < k; ++i) {
    int f;
    t[i] = bvh.first_ray_hit(O.row(i).transpose(), D.row(i).transpose(), t_min, t_max, f);
    face[i] = f;
  }
}

}  // namespace geometry
