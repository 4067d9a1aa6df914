// AABB tree, exact closest point and pseudonormal signed distance (closest_point_bvh.h).
#include "geometry/closest_point_bvh.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <tuple>

namespace geometry {

using Eigen::Vector3d;

namespace {

// Small leaves: the per-triangle test is cheap, the box test about as cheap,
// so a few triangles per leaf keeps both the tree shallow and leaves tight.
constexpr int kLeafSize = 4;

// Squared distance from p to the box [lo, hi] (0 inside).
inline double box_sqr_dist(const Vector3d &p, const Vector3d &lo, const Vector3d &hi) {
  double d2 = 0.0;
  for (int a = 0; a < 3; ++a) {
    double t = p[a] < lo[a] ? lo[a] - p[a] : (p[a] > hi[a] ? p[a] - hi[a] : 0.0);
    d2 += t * t;
  }
  return d2;
}

// Closest point of segment [a,b] to p; t in [0,1] along it.
inline double closest_on_segment(const Vector3d &p, const Vector3d &a, const Vector3d &b, double &t) {
  Vector3d ab = b - a;
  double l2 = ab.squaredNorm();
  t = l2 > 0 ? std::clamp((p - a).dot(ab) / l2, 0.0, 1.0) : 0.0;
  return (a + t * ab - p).squaredNorm();
}

// Ericson's region test (Real-Time Collision Detection §5.1.5). Besides the
// point it reports the Voronoi region (vertex / edge / face) it came from:
// the signed distance needs the normal of exactly that feature.
inline double closest_on_triangle(const Vector3d &p, const Vector3d &a, const Vector3d &b,
                                  const Vector3d &c, Vector3d &bary, Vector3d &q, int &feature) {
  const Vector3d ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) {
    bary = {1, 0, 0}; q = a; feature = MeshBVH::kVertex0;
    return (p - q).squaredNorm();
  }
  const Vector3d bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) {
    bary = {0, 1, 0}; q = b; feature = MeshBVH::kVertex1;
    return (p - q).squaredNorm();
  }
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) {
    const double v = (d1 - d3) > 0 ? d1 / (d1 - d3) : 0.0;
    bary = {1 - v, v, 0}; q = a + v * ab; feature = MeshBVH::kEdge01;
    return (p - q).squaredNorm();
  }
  const Vector3d cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) {
    bary = {0, 0, 1}; q = c; feature = MeshBVH::kVertex2;
    return (p - q).squaredNorm();
  }
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) {
    const double w = (d2 - d6) > 0 ? d2 / (d2 - d6) : 0.0;
    bary = {1 - w, 0, w}; q = a + w * ac; feature = MeshBVH::kEdge20;
    return (p - q).squaredNorm();
  }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
    const double den = (d4 - d3) + (d5 - d6);
    const double w = den > 0 ? (d4 - d3) / den : 0.0;
    bary = {0, 1 - w, w}; q = b + w * (c - b); feature = MeshBVH::kEdge12;
    return (p - q).squaredNorm();
  }
  const double denom = va + vb + vc;  // = |ab x ac|^2 >= 0
  if (!(denom > 0)) {
    // Degenerate (collinear) triangle: rounding can leave no region matched;
    // its closest point is then on one of its edges.
    double t0, t1, t2;
    double e0 = closest_on_segment(p, a, b, t0), e1 = closest_on_segment(p, b, c, t1),
           e2 = closest_on_segment(p, c, a, t2);
    if (e0 <= e1 && e0 <= e2) { bary = {1 - t0, t0, 0}; feature = MeshBVH::kEdge01; }
    else if (e1 <= e2) { bary = {0, 1 - t1, t1}; feature = MeshBVH::kEdge12; }
    else { bary = {t2, 0, 1 - t2}; feature = MeshBVH::kEdge20; }
    q = bary[0] * a + bary[1] * b + bary[2] * c;
    return (p - q).squaredNorm();
  }
  const double v = vb / denom, w = vc / denom;
  bary = {1 - v - w, v, w}; q = a + v * ab + w * ac; feature = MeshBVH::kFace;
  return (p - q).squaredNorm();
}

}  // namespace

MeshBVH::MeshBVH(const Eigen::Ref<const RowMatX3d> &V, const Eigen::Ref<const RowMatX3i> &F)
    : V_(V), F_(F) {
  const int n = int(V_.rows()), m = int(F_.rows());
  for (int f = 0; f < m; ++f)
    for (int k = 0; k < 3; ++k)
      if (F_(f, k) < 0 || F_(f, k) >= n)
        throw std::invalid_argument("MeshBVH: face " + std::to_string(f) + " has vertex index " +
                                    std::to_string(F_(f, k)) + " outside [0, " +
                                    std::to_string(n) + ")");
  if (!V_.allFinite()) throw std::invalid_argument("MeshBVH: V contains NaN or infinity");

  // Pseudonormals (Bærentzen & Aanæs): face = unit normal; edge = sum of the
  // unit normals of its faces (equal angle weights pi); vertex = sum of unit
  // normals weighted by the incident angle.
  face_normal_.setZero(m, 3);
  vertex_normal_.setZero(n, 3);
  edge_normal_.setZero(3 * (size_t)m, 3);
  for (int f = 0; f < m; ++f) {
    const Vector3d x[3] = {V_.row(F_(f, 0)), V_.row(F_(f, 1)), V_.row(F_(f, 2))};
    Vector3d nrm = (x[1] - x[0]).cross(x[2] - x[0]);
    const double len = nrm.norm();
    if (!(len > 0)) continue;  // degenerate: contributes no direction
    nrm /= len;
    face_normal_.row(f) = nrm;
    for (int k = 0; k < 3; ++k) {
      const Vector3d e1 = x[(k + 1) % 3] - x[k], e2 = x[(k + 2) % 3] - x[k];
      const double angle = std::atan2(e1.cross(e2).norm(), e1.dot(e2));
      vertex_normal_.row(F_(f, k)) += angle * nrm;
    }
  }
  // Edge adjacency by sorting undirected edge keys (deterministic, no hashing).
  std::vector<std::pair<uint64_t, int>> edges;
  edges.reserve(3 * (size_t)m);
  for (int f = 0; f < m; ++f)
    for (int k = 0; k < 3; ++k) {
      uint64_t u = (uint32_t)F_(f, k), v = (uint32_t)F_(f, (k + 1) % 3);
      if (u > v) std::swap(u, v);
      edges.emplace_back((u << 32) | v, 3 * f + k);
    }
  std::sort(edges.begin(), edges.end());
  for (size_t i = 0; i < edges.size();) {
    size_t j = i;
    Vector3d sum = Vector3d::Zero();
    while (j < edges.size() && edges[j].first == edges[i].first) {
      sum += face_normal_.row(edges[j].second / 3).transpose();
      ++j;
    }
    for (size_t r = i; r < j; ++r) edge_normal_.row(edges[r].second) = sum;
    i = j;
  }

  if (m == 0) return;
  std::vector<int> order(m);
  std::vector<Vector3d> centroids(m);
  for (int f = 0; f < m; ++f) {
    order[f] = f;
    centroids[f] = (V_.row(F_(f, 0)) + V_.row(F_(f, 1)) + V_.row(F_(f, 2))).transpose() / 3.0;
  }
  nodes_.reserve(2 * (size_t)m / kLeafSize + 2);
  tris_.reserve(m);
  build(order, centroids, 0, m);
}

// Median split on the longest axis of the centroid box: O(m log m), balanced,
// good enough for the near-uniform meshes here (SAH buys little for them).
int MeshBVH::build(std::vector<int> &order, std::vector<Vector3d> &centroids, int begin, int end) {
  const int idx = int(nodes_.size());
  nodes_.emplace_back();
  Vector3d lo = Vector3d::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
  Vector3d clo = lo, chi = hi;
  for (int i = begin; i < end; ++i) {
    const int f = order[i];
    for (int k = 0; k < 3; ++k) {
      lo = lo.cwiseMin(V_.row(F_(f, k)).transpose());
      hi = hi.cwiseMax(V_.row(F_(f, k)).transpose());
    }
    clo = clo.cwiseMin(centroids[f]);
    chi = chi.cwiseMax(centroids[f]);
  }
  nodes_[idx].lo = lo;
  nodes_[idx].hi = hi;
  int axis;
  const double extent = (chi - clo).maxCoeff(&axis);
  if (end - begin <= kLeafSize || !(extent > 0)) {
    nodes_[idx].first = int(tris_.size());
    nodes_[idx].count = end - begin;
    for (int i = begin; i < end; ++i) {
      const int f = order[i];
      tris_.push_back({V_.row(F_(f, 0)), V_.row(F_(f, 1)), V_.row(F_(f, 2)), f});
    }
    return idx;
  }
  const int mid = begin + (end - begin) / 2;
  std::nth_element(order.begin() + begin, order.begin() + mid, order.begin() + end,
                   [&](int x, int y) {
                     return centroids[x][axis] < centroids[y][axis] ||
                            (centroids[x][axis] == centroids[y][axis] && x < y);
                   });
  build(order, centroids, begin, mid);  // left child is idx + 1
  const int right = build(order, centroids, mid, end);
  nodes_[idx].first = right;
  nodes_[idx].count = 0;
  return idx;
}

MeshBVH::Hit MeshBVH::closest_point(const Vector3d &p, double max_sqr_dist, int hint_face) const {
  Hit best;
  best.sqr_dist = max_sqr_dist;
  if (nodes_.empty() || !p.allFinite()) return best;
  Vector3d bary, q;
  int feature;
  if (hint_face >= 0 && hint_face < n_faces()) {
    // Same function as in the leaves below, so the hint's distance is
    // bit-identical to the one the traversal will compute for that face.
    const double d2 = closest_on_triangle(p, V_.row(F_(hint_face, 0)), V_.row(F_(hint_face, 1)),
                                          V_.row(F_(hint_face, 2)), bary, q, feature);
    if (d2 < best.sqr_dist) {
      best.sqr_dist = d2; best.face = hint_face; best.bary = bary; best.point = q;
      best.feature = feature;
    }
  }
  // Balanced tree: depth ~ log2(m / kLeafSize); 128 entries cover any mesh.
  struct Entry { int node; double d2; };
  Entry stack[128];
  int top = 0;
  stack[top++] = {0, box_sqr_dist(p, nodes_[0].lo, nodes_[0].hi)};
  while (top > 0) {
    const Entry e = stack[--top];
    // "> best" (not ">=") keeps boxes that may hold an equally close face
    // with a smaller index: the tie rule must not depend on traversal order.
    if (e.d2 > best.sqr_dist) continue;
    const Node &nd = nodes_[e.node];
    if (nd.count > 0) {
      for (int i = nd.first; i < nd.first + nd.count; ++i) {
        const Tri &t = tris_[i];
        const double d2 = closest_on_triangle(p, t.a, t.b, t.c, bary, q, feature);
        if (d2 < best.sqr_dist || (d2 == best.sqr_dist && best.face >= 0 && t.face < best.face)) {
          best.sqr_dist = d2; best.face = t.face; best.bary = bary; best.point = q;
          best.feature = feature;
        }
      }
    } else {
      const int l = e.node + 1, r = nd.first;
      const double dl = box_sqr_dist(p, nodes_[l].lo, nodes_[l].hi);
      const double dr = box_sqr_dist(p, nodes_[r].lo, nodes_[r].hi);
      // Push the farther child first so the nearer one is searched first and
      // tightens the bound early.
      if (dl <= dr) {
        if (dr <= best.sqr_dist) stack[top++] = {r, dr};
        if (dl <= best.sqr_dist) stack[top++] = {l, dl};
      } else {
        if (dl <= best.sqr_dist) stack[top++] = {l, dl};
        if (dr <= best.sqr_dist) stack[top++] = {r, dr};
      }
    }
  }
  return best;
}

Vector3d MeshBVH::pseudonormal(const Hit &hit) const {
  const int f = hit.face;
  switch (hit.feature) {
    case kVertex0: case kVertex1: case kVertex2:
      return vertex_normal_.row(F_(f, hit.feature - kVertex0));
    case kEdge01: return edge_normal_.row(3 * f + 0);
    case kEdge12: return edge_normal_.row(3 * f + 1);
    case kEdge20: return edge_normal_.row(3 * f + 2);
    default: return face_normal_.row(f);
  }
}

double MeshBVH::signed_distance(const Vector3d &p, Hit *hit_out, int hint_face) const {
  const Hit hit = closest_point(p, std::numeric_limits<double>::infinity(), hint_face);
  double d = std::numeric_limits<double>::quiet_NaN();
  if (hit.face >= 0) {
    d = std::sqrt(hit.sqr_dist);
    if ((p - hit.point).dot(pseudonormal(hit)) < 0) d = -d;
  }
  if (hit_out) *hit_out = hit;
  return d;
}

void MeshBVH::faces_within(const Vector3d &p, double radius, std::vector<Hit> &out) const {
  if (nodes_.empty() || !p.allFinite() || !(radius > 0)) return;
  const double r2 = radius * radius;
  Vector3d bary, q;
  int feature;
  int stack[128];
  int top = 0;
  stack[top++] = 0;
  while (top > 0) {
    const Node &nd = nodes_[stack[--top]];
    if (box_sqr_dist(p, nd.lo, nd.hi) >= r2) continue;
    if (nd.count > 0) {
      for (int i = nd.first; i < nd.first + nd.count; ++i) {
        const Tri &t = tris_[i];
        const double d2 = closest_on_triangle(p, t.a, t.b, t.c, bary, q, feature);
        if (d2 < r2) {
          Hit h;
          h.sqr_dist = d2; h.face = t.face; h.bary = bary; h.point = q; h.feature = feature;
          out.push_back(h);
        }
      }
    } else {
      stack[top++] = nd.first;
      stack[top++] = int(&nd - nodes_.data()) + 1;
    }
  }
}

void closest_points(const MeshBVH &bvh, const Eigen::Ref<const MeshBVH::RowMatX3d> &P, Eigen::VectorXd &dist,
                    Eigen::VectorXi &face, MeshBVH::RowMatX3d &bary, MeshBVH::RowMatX3d &point) {
  const Eigen::Index k = P.rows();
  dist.resize(k);
  face.resize(k);
  bary.resize(k, 3);
  point.resize(k, 3);
  constexpr double kInf = std::numeric_limits<double>::infinity();
  // Queries usually come in coherent order (pixels, grid rows): the previous
  // answer of the same thread seeds the bound.
#pragma omp parallel
  {
    int hint = -1;
#pragma omp for schedule(dynamic, 256)
    for (Eigen::Index i = 0; i < k; ++i) {
      const MeshBVH::Hit h = bvh.closest_point(P.row(i).transpose(), kInf, hint);
      hint = h.face;
      dist[i] = std::sqrt(h.sqr_dist);
      face[i] = h.face;
      bary.row(i) = h.bary;
      point.row(i) = h.point;
    }
  }
}

Eigen::VectorXd signed_distances(const MeshBVH &bvh, const Eigen::Ref<const MeshBVH::RowMatX3d> &P) {
  const Eigen::Index k = P.rows();
  Eigen::VectorXd d(k);
#pragma omp parallel
  {
    MeshBVH::Hit h;
#pragma omp for schedule(dynamic, 256)
    for (Eigen::Index i = 0; i < k; ++i) d[i] = bvh.signed_distance(P.row(i).transpose(), &h, h.face);
  }
  return d;
}

}  // namespace geometry
