// Which drops touch (thesis §2.4.3, detection half of the merging): every drop
// keeps a bounding box; for pairs whose boxes overlap, the faces of each drop
// inside the overlap box are tested edge against face (Möller–Trumbore
// segment–triangle). Candidate face pairs come from a sweep over the x
// extents of their boxes (the AABB culling the thesis gets from its AABB tree).
// The Boolean union is sim/droplets_merge.py's (manifold3d).
#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include "drops/merge_detection.h"

namespace drops {

using Eigen::Vector3d;

void drop_bounds(const DropMesh &mesh, RowMatX3d &lo, RowMatX3d &hi) {
  const int k = mesh.n_drops;
  lo = RowMatX3d::Constant(k, 3, std::numeric_limits<double>::infinity());
  hi = RowMatX3d::Constant(k, 3, -std::numeric_limits<double>::infinity());
  for (int i = 0; i < mesh.n_vertices(); ++i) {
    const int d = mesh.drop_of_vertex[i];
    if (d < 0) continue;
    lo.row(d) = lo.row(d).cwiseMin(mesh.V.row(i));
    hi.row(d) = hi.row(d).cwiseMax(mesh.V.row(i));
  }
}

namespace {

// Segment p->q against triangle (a,b,c). The crossing point may lie on the
// triangle's boundary (two mirror-symmetric drops meet edge on edge), but not
// at an end of the segment, and coplanar touching is no crossing: the
// coincident cap triangles and shared points a pinch-off leaves do not count.
bool segment_hits_triangle(const Vector3d &p, const Vector3d &q, const Vector3d &a, const Vector3d &b,
                           const Vector3d &c) {
  const Vector3d dir = q - p, e1 = b - a, e2 = c - a;
  const Vector3d h = dir.cross(e2);
  const double det = e1.dot(h);
  const double scale = e1.norm() * e2.norm() * dir.norm();
  if (std::abs(det) <= 1e-12 * scale) return false;  // parallel (coplanar touching is no crossing)
  const double inv = 1.0 / det;
  const Vector3d s = p - a;
  const double u = inv * s.dot(h);
  if (u < -1e-12 || u > 1 + 1e-12) return false;
  const Vector3d qv = s.cross(e1);
  const double v = inv * dir.dot(qv);
  if (v < -1e-12 || u + v > 1 + 1e-12) return false;
  const double t = inv * e2.dot(qv);
  return t > 1e-9 && t < 1 - 1e-9;
}

struct Box {
  Vector3d lo, hi;
  int face;
  int side;  // 0: drop a, 1: drop b
};

bool triangles_cross(const DropMesh &m, int f, int g) {
  const Vector3d A[3] = {m.V.row(m.F(f, 0)), m.V.row(m.F(f, 1)), m.V.row(m.F(f, 2))};
  const Vector3d B[3] = {m.V.row(m.F(g, 0)), m.V.row(m.F(g, 1)), m.V.row(m.F(g, 2))};
  for (int k = 0; k < 3; ++k) {
    if (segment_hits_triangle(A[k], A[(k + 1) % 3], B[0], B[1], B[2])) return true;
    if (segment_hits_triangle(B[k], B[(k + 1) % 3], A[0], A[1], A[2])) return true;
  }
  return false;
}

}  // namespace

std::vector<std::pair<int, int>> intersecting_drops(const DropMesh &mesh, bool cull_boxes) {
  std::vector<std::pair<int, int>> out;
  const int k = mesh.n_drops;
  if (k < 2) return out;
  RowMatX3d lo, hi;
  drop_bounds(mesh, lo, hi);
  // faces of each drop
  std::vector<std::vector<int>> faces(k);
  for (int f = 0; f < mesh.n_faces(); ++f) faces[mesh.drop_of_vertex[mesh.F(f, 0)]].push_back(f);
  // drop pairs with overlapping boxes: sweep over x
  std::vector<int> order(k);
  for (int d = 0; d < k; ++d) order[d] = d;
  std::sort(order.begin(), order.end(), [&](int x, int y) { return lo(x, 0) < lo(y, 0); });
  std::vector<std::pair<int, int>> candidates;
  for (int i = 0; i < k; ++i)
    for (int j = i + 1; j < k; ++j) {
      const int a = order[i], b = order[j];
      if (cull_boxes && lo(b, 0) > hi(a, 0)) break;
      if (!cull_boxes ||
          ((lo.row(a).array() <= hi.row(b).array()).all() && (lo.row(b).array() <= hi.row(a).array()).all()))
        candidates.emplace_back(std::min(a, b), std::max(a, b));
    }
  std::sort(candidates.begin(), candidates.end());
  std::vector<char> hit(candidates.size(), 0);
#pragma omp parallel for schedule(dynamic) if (candidates.size() > 4)
  for (int c = 0; c < int(candidates.size()); ++c) {
    const auto [a, b] = candidates[c];
    const double inf = std::numeric_limits<double>::infinity();
    const Vector3d olo = cull_boxes ? Vector3d(lo.row(a).cwiseMax(lo.row(b))) : Vector3d::Constant(-inf);
    const Vector3d ohi = cull_boxes ? Vector3d(hi.row(a).cwiseMin(hi.row(b))) : Vector3d::Constant(inf);
    std::vector<Box> boxes;
    for (int side = 0; side < 2; ++side)
      for (int f : faces[side ? b : a]) {
        Vector3d flo = mesh.V.row(mesh.F(f, 0)), fhi = flo;
        for (int q = 1; q < 3; ++q) {
          flo = flo.cwiseMin(Vector3d(mesh.V.row(mesh.F(f, q))));
          fhi = fhi.cwiseMax(Vector3d(mesh.V.row(mesh.F(f, q))));
        }
        if ((flo.array() > ohi.array()).any() || (fhi.array() < olo.array()).any()) continue;
        boxes.push_back({flo, fhi, f, side});
      }
    std::sort(boxes.begin(), boxes.end(), [](const Box &x, const Box &y) { return x.lo[0] < y.lo[0]; });
    bool found = false;
    for (size_t i = 0; i < boxes.size() && !found; ++i)
      for (size_t j = i + 1; j < boxes.size(); ++j) {
        if (boxes[j].lo[0] > boxes[i].hi[0]) break;
        if (boxes[j].side == boxes[i].side) continue;
        if ((boxes[i].lo.array() > boxes[j].hi.array()).any() || (boxes[j].lo.array() > boxes[i].hi.array()).any())
          continue;
        if (triangles_cross(mesh, boxes[i].face, boxes[j].face)) {
          found = true;
          break;
        }
      }
    hit[c] = found;
  }
  for (size_t c = 0; c < candidates.size(); ++c)
    if (hit[c]) out.push_back(candidates[c]);
  return out;
}

}  // namespace drops
