// Health of a drop mesh (drops/mesh_health.h): what must hold after every step —
// every edge shared by exactly two faces with opposite directions (closed,
// oriented 2-manifold), no face turned over against its neighbours, no
// degenerate face, no NaN. The tests and the pipeline's per-step check call it.
#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include "drops/mesh_health.h"

namespace drops {

using Eigen::Vector3d;

MeshHealth mesh_health(const RowMatX3d &V, const RowMatX3i &F, const std::vector<char> *attached) {
  MeshHealth h;
  const int n = int(V.rows()), m = int(F.rows());
  for (int i = 0; i < n; ++i)
    if (!V.row(i).allFinite()) ++h.non_finite_vertices;
  std::vector<char> used(n, 0);
  struct HalfEdge {
    int lo, hi, f;
    bool forward;  // stored as lo -> hi
  };
  std::vector<HalfEdge> he;
  he.reserve(3 * m);
  RowMatX3d N(m, 3);
  for (int f = 0; f < m; ++f) {
    const int a = F(f, 0), b = F(f, 1), c = F(f, 2);
    used[a] = used[b] = used[c] = 1;
    const Vector3d pa = V.row(a), pb = V.row(b), pc = V.row(c);
    Vector3d nf = (pb - pa).cross(pc - pa);
    const double l = nf.norm();
    if (a == b || b == c || a == c || !(l > 0)) ++h.degenerate_faces;
    N.row(f) = l > 0 ? Vector3d(nf / l) : Vector3d::Zero();
    const Vector3d P[3] = {pa, pb, pc};
    for (int k = 0; k < 3; ++k) {
      const Vector3d u = P[(k + 1) % 3] - P[k], w = P[(k + 2) % 3] - P[k];
      const double s = u.norm() * w.norm();
      if (s > 0) h.min_angle_deg = std::min(h.min_angle_deg, std::acos(std::clamp(u.dot(w) / s, -1.0, 1.0)) * 180 / M_PI);
      const int x = F(f, k), y = F(f, (k + 1) % 3);
      he.push_back({std::min(x, y), std::max(x, y), f, x < y});
    }
  }
  for (int i = 0; i < n; ++i)
    if (!used[i]) ++h.unused_vertices;
  std::sort(he.begin(), he.end(), [](const HalfEdge &p, const HalfEdge &q) {
    return p.lo != q.lo ? p.lo < q.lo : p.hi < q.hi;
  });
  RowMatX3d nbr = RowMatX3d::Zero(m, 3);
  for (size_t i = 0; i < he.size();) {
    size_t j = i;
    while (j < he.size() && he[j].lo == he[i].lo && he[j].hi == he[i].hi) ++j;
    if (j - i != 2) {
      ++h.non_manifold_edges;
    } else {
      if (he[i].forward == he[i + 1].forward) ++h.inconsistent_edges;
      // The contact line is a crease of the contact angle (a 20° wedge is legal):
      // across it a patch face and a liquid face are not compared.
      bool crease = false;
      if (attached) {
        auto patch = [&](int f) { return (*attached)[F(f, 0)] && (*attached)[F(f, 1)] && (*attached)[F(f, 2)]; };
        crease = patch(he[i].f) != patch(he[i + 1].f);
      }
      if (!crease) {
        nbr.row(he[i].f) += N.row(he[i + 1].f);
        nbr.row(he[i + 1].f) += N.row(he[i].f);
      }
    }
    i = j;
  }
  for (int f = 0; f < m; ++f)
    if (N.row(f).squaredNorm() > 0 && N.row(f).dot(nbr.row(f)) < 0) ++h.inverted_faces;
  return h;
}

}  // namespace drops
