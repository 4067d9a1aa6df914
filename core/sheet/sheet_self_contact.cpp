// Self-contact barrier of the thermoforming sheet (sheet/sheet_self_contact.h).
#include "sheet/sheet_self_contact.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <vector>

#include <Eigen/Geometry>

#ifdef _OPENMP
#include <omp.h>
#endif

namespace sheet {

namespace {

using Vec3 = Eigen::Vector3d;

inline Vec3 at(const double *x, int i) { return Vec3(x[3 * i], x[3 * i + 1], x[3 * i + 2]); }

// Adds the seconds of its lifetime to `sum`.
struct Timer {
  explicit Timer(double &sum) : sum_(sum), t0_(std::chrono::steady_clock::now()) {}
  ~Timer() { sum_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0_).count(); }
  double &sum_;
  std::chrono::steady_clock::time_point t0_;
};

struct Box {
  Vec3 lo, hi;
  void grow(const Vec3 &p) { lo = lo.cwiseMin(p); hi = hi.cwiseMax(p); }
};

// The box of vertices vs[0..k) over the motion xa -> xb, widened by r.
Box motion_box(const int *vs, int k, const double *xa, const double *xb, double r) {
  Box b{at(xa, vs[0]), at(xa, vs[0])};
  for (int i = 0; i < k; ++i) { b.grow(at(xa, vs[i])); b.grow(at(xb, vs[i])); }
  b.lo.array() -= r;
  b.hi.array() += r;
  return b;
}

inline bool overlap(const Box &a, const Box &b) {
  return (a.lo.array() <= b.hi.array()).all() && (b.lo.array() <= a.hi.array()).all();
}

// A uniform grid of boxes (CSR of cell -> items); the cell is the boxes' mean
// extent, so a box covers a few cells and a cell holds a few boxes.
class BoxGrid {
 public:
  // The boxes of the items ids (indices into boxes).
  BoxGrid(const std::vector<Box> &boxes, const std::vector<int> &ids) : boxes_(boxes) {
    if (ids.empty()) return;
    Box all = boxes[ids[0]];
    double ext = 0.0;
    for (int i : ids) { all.grow(boxes[i].lo); all.grow(boxes[i].hi); ext += (boxes[i].hi - boxes[i].lo).maxCoeff(); }
    lo_ = all.lo;
    cell_ = std::max(ext / ids.size(), 1e-9);
    for (;;) {  // bounded memory however spread the sheet is
      for (int k = 0; k < 3; ++k) dim_[k] = std::max(1, (int)std::ceil((all.hi[k] - lo_[k]) / cell_) + 1);
      if ((double)dim_[0] * dim_[1] * dim_[2] <= 4e6) break;
      cell_ *= 1.5;
    }
    const size_t nc = (size_t)dim_[0] * dim_[1] * dim_[2];
    start_.assign(nc + 1, 0);
    for (int i : ids) for_cells(boxes[i], [&](size_t c) { ++start_[c + 1]; });
    for (size_t c = 0; c < nc; ++c) start_[c + 1] += start_[c];
    items_.resize(start_[nc]);
    std::vector<int> fill(start_.begin(), start_.end() - 1);
    for (int i : ids) for_cells(boxes[i], [&](size_t c) { items_[fill[c]++] = i; });
    empty_ = false;
  }
  // f(item) for every item whose box overlaps q (an item may come more than once).
  template <class F>
  void query(const Box &q, F f) const {
    if (empty_) return;
    for_cells(q, [&](size_t c) {
      for (int k = start_[c]; k < start_[c + 1]; ++k)
        if (overlap(q, boxes_[items_[k]])) f(items_[k]);
    });
  }

 private:
  template <class F>
  void for_cells(const Box &b, F f) const {
    int i0[3], i1[3];
    for (int k = 0; k < 3; ++k) {
      i0[k] = std::clamp((int)std::floor((b.lo[k] - lo_[k]) / cell_), 0, dim_[k] - 1);
      i1[k] = std::clamp((int)std::floor((b.hi[k] - lo_[k]) / cell_), 0, dim_[k] - 1);
    }
    for (int z = i0[2]; z <= i1[2]; ++z)
      for (int y = i0[1]; y <= i1[1]; ++y)
        for (int x = i0[0]; x <= i1[0]; ++x) f(((size_t)z * dim_[1] + y) * dim_[0] + x);
  }
  const std::vector<Box> &boxes_;
  bool empty_ = true;
  Vec3 lo_ = Vec3::Zero();
  double cell_ = 1.0;
  int dim_[3] = {1, 1, 1};
  std::vector<int> start_, items_;
};

inline bool is_fixed(const SelfContactMesh &M, int v) { return M.fixed && M.fixed[v]; }

// The primitives (k vertices each) of `vs` (count k * n_items) that move: at least one free vertex.
std::vector<int> moving_items(const SelfContactMesh &M, const int *vs, int k, int n_items) {
  std::vector<int> out;
  for (int i = 0; i < n_items; ++i) {
    bool moving = false;
    for (int j = 0; j < k; ++j) moving |= !is_fixed(M, vs[k * i + j]);
    if (moving) out.push_back(i);
  }
  return out;
}

std::vector<int> all_items(int n_items) {
  std::vector<int> out(n_items);
  for (int i = 0; i < n_items; ++i) out[i] = i;
  return out;
}

// Closest point of the triangle (a, b, c) to p (Ericson §5.1.5) as barycentrics.
void closest_on_triangle(const Vec3 &p, const Vec3 &a, const Vec3 &b, const Vec3 &c, double bc[3]) {
  const Vec3 ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) { bc[0] = 1; bc[1] = 0; bc[2] = 0; return; }
  const Vec3 bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) { bc[0] = 0; bc[1] = 1; bc[2] = 0; return; }
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) { const double v = d1 / (d1 - d3); bc[0] = 1 - v; bc[1] = v; bc[2] = 0; return; }
  const Vec3 cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) { bc[0] = 0; bc[1] = 0; bc[2] = 1; return; }
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) { const double w = d2 / (d2 - d6); bc[0] = 1 - w; bc[1] = 0; bc[2] = w; return; }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
    const double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    bc[0] = 0; bc[1] = 1 - w; bc[2] = w;
    return;
  }
  const double den = va + vb + vc;
  if (!(den > 0)) { bc[0] = 1; bc[1] = 0; bc[2] = 0; return; }  // degenerate: cannot be reached past the edge tests
  bc[1] = vb / den;
  bc[2] = vc / den;
  bc[0] = 1 - bc[1] - bc[2];
}

// Closest points of the segments p1-q1 and p2-q2 (Ericson §5.1.9): parameters s, t.
void closest_on_segments(const Vec3 &p1, const Vec3 &q1, const Vec3 &p2, const Vec3 &q2, double *s, double *t) {
  const Vec3 d1 = q1 - p1, d2 = q2 - p2, r = p1 - p2;
  const double a = d1.squaredNorm(), e = d2.squaredNorm(), f = d2.dot(r);
  const double tiny = 1e-30;
  if (a <= tiny && e <= tiny) { *s = *t = 0; return; }
  if (a <= tiny) { *s = 0; *t = std::clamp(f / e, 0.0, 1.0); return; }
  const double c = d1.dot(r);
  if (e <= tiny) { *t = 0; *s = std::clamp(-c / a, 0.0, 1.0); return; }
  const double b = d1.dot(d2), den = a * e - b * b;
  // parallel segments: any s is a minimiser of the line distance, the clamps below find the segments'
  *s = den > 1e-14 * a * e ? std::clamp((b * f - c * e) / den, 0.0, 1.0) : 0.0;
  *t = (b * *s + f) / e;
  if (*t < 0) { *t = 0; *s = std::clamp(-c / a, 0.0, 1.0); }
  else if (*t > 1) { *t = 1; *s = std::clamp((b - c) / a, 0.0, 1.0); }
}

// A pair's bound on how fast its distance can shrink along dx: the largest
// motion of either side relative to the pair's mean motion (translations do
// not change a distance), summed.
double relative_motion_bound(const ContactPair &c, const double *dx) {
  Vec3 mean = Vec3::Zero();
  for (int i = 0; i < 4; ++i) mean += at(dx, c.v[i]);
  mean /= 4.0;
  const int split = c.kind == 0 ? 1 : 2;  // side one: the vertex, or the first edge
  double l1 = 0.0, l2 = 0.0;
  for (int i = 0; i < 4; ++i) {
    const double l = (at(dx, c.v[i]) - mean).norm();
    if (i < split) l1 = std::max(l1, l); else l2 = std::max(l2, l);
  }
  return l1 + l2;
}

// Conservative advancement of one pair along x + s dx, s in [0, t_max]: d is
// 1-Lipschitz in t with constant L, so an advance of 0.9 (d - f) / L keeps
// d > f = floor(d0); the advances shrink as the pair nears f, and the t
// reached after a bounded number of them is returned (still d > f).
template <class Floor>
double pair_step_bound(const ContactPair &c, const double *x, const double *dx, double t_max,
                       std::vector<double> &xt, Floor floor) {
  const double L = relative_motion_bound(c, dx);
  double w[4];
  const double d0 = pair_distance(c, x, w, nullptr);
  if (!(d0 > 0)) return 0.0;
  if (!(L > 0)) return t_max;
  const double f = floor(d0);
  ContactPair local = c;
  for (int i = 0; i < 4; ++i) local.v[i] = i;
  xt.resize(12);
  double t = 0.0, d = d0;
  for (int it = 0; it < 100; ++it) {
    const double step = 0.9 * (d - f) / L;
    if (t + step >= t_max) return t_max;
    if (step < 1e-4 * t_max) break;  // converging onto the floor: this pair decides the step
    t += step;
    for (int i = 0; i < 4; ++i)
      for (int r = 0; r < 3; ++r) xt[3 * i + r] = x[3 * c.v[i] + r] + t * dx[3 * c.v[i] + r];
    d = pair_distance(local, xt.data(), w, nullptr);
  }
  return t;
}

std::vector<Box> edge_boxes(const SelfContactMesh &M, const double *xa, const double *xb) {
  std::vector<Box> b(M.edges.size() / 2);
  for (size_t e = 0; e < b.size(); ++e) b[e] = motion_box(&M.edges[2 * e], 2, xa, xb, 0.0);
  return b;
}

int thread_count() {
#ifdef _OPENMP
  return omp_get_max_threads();
#else
  return 1;
#endif
}

int thread_id() {
#ifdef _OPENMP
  return omp_get_thread_num();
#else
  return 0;
#endif
}

// The Gauss-Newton blocks d2b w_i w_j n nᵀ of the active pairs act (weights
// W (4 per pair), normals N (3 per pair)) as triplets on the free DOFs, filled
// in parallel into slots counted beforehand. w_i = 0 (closest point on an
// edge or a vertex) couples nothing.
// sin²θ below which two edges count as nearly parallel (θ ~ 1.8°; IPC's ε_x is 1e-3 of |e1|²|e2|², the same angle)
constexpr double kEdgeMollifierEps = 1e-3;

void append_hessian(const std::vector<ContactPair> &pairs, const std::vector<int> &act, const std::vector<double> &W,
                    const std::vector<double> &N, const std::vector<double> &D2B, const std::vector<int> &free_id,
                    std::vector<Eigen::Triplet<double, int>> &H) {
  const int na = (int)act.size();
  auto live = [&](int a, int i) { return free_id[pairs[act[a]].v[i]] >= 0 && W[4 * a + i] != 0.0; };
  std::vector<size_t> start(na + 1, 0);
  for (int a = 0; a < na; ++a) {
    int k = 0;
    for (int i = 0; i < 4; ++i) k += live(a, i);
    start[a + 1] = start[a] + 9 * (size_t)k * k;
  }
  const size_t base = H.size();
  H.resize(base + start[na]);
#pragma omp parallel for schedule(static)
  for (int a = 0; a < na; ++a) {
    const ContactPair &c = pairs[act[a]];
    const Vec3 n(N[3 * a], N[3 * a + 1], N[3 * a + 2]);
    const Eigen::Matrix3d nn = D2B[a] * n * n.transpose();
    size_t o = base + start[a];
    for (int i = 0; i < 4; ++i) {
      if (!live(a, i)) continue;
      const int fi = free_id[c.v[i]];
      for (int j = 0; j < 4; ++j) {
        if (!live(a, j)) continue;
        const int fj = free_id[c.v[j]];
        const double ww = W[4 * a + i] * W[4 * a + j];
        for (int r = 0; r < 3; ++r)
          for (int q = 0; q < 3; ++q) H[o++] = Eigen::Triplet<double, int>(3 * fi + r, 3 * fj + q, ww * nn(r, q));
      }
    }
  }
}

}  // namespace

void build_self_contact_mesh(int n, int m, const int *faces, const bool *fixed, SelfContactMesh &M) {
  M.n = n;
  M.m = m;
  M.faces = faces;
  M.fixed = fixed;
  std::vector<std::pair<int, int>> e;
  e.reserve((size_t)3 * m);
  for (int t = 0; t < m; ++t)
    for (int k = 0; k < 3; ++k) {
      const int a = faces[3 * t + k], b = faces[3 * t + (k + 1) % 3];
      e.emplace_back(std::min(a, b), std::max(a, b));
    }
  std::sort(e.begin(), e.end());
  e.erase(std::unique(e.begin(), e.end()), e.end());
  M.edges.resize(2 * e.size());
  for (size_t i = 0; i < e.size(); ++i) { M.edges[2 * i] = e[i].first; M.edges[2 * i + 1] = e[i].second; }
}

void self_contact_candidates(const SelfContactMesh &M, const double *xa, const double *xb, double inflate,
                             std::vector<ContactPair> &out) {
  std::vector<Box> tri(M.m);
  for (int t = 0; t < M.m; ++t) tri[t] = motion_box(M.faces + 3 * t, 3, xa, xb, 0.0);
  const std::vector<Box> edg = edge_boxes(M, xa, xb);
  const int ne = (int)edg.size();
  // a fixed primitive only meets moving ones: most of the sheet is fixed once attached
  const BoxGrid tri_all(tri, all_items(M.m)), tri_moving(tri, moving_items(M, M.faces, 3, M.m));
  const BoxGrid edge_all(edg, all_items(ne));
  std::vector<char> edge_moving(ne, 0);
  for (int e : moving_items(M, M.edges.data(), 2, ne)) edge_moving[e] = 1;
  // static boxes: the list keeps only pairs truly closer than `inflate`
  const bool exact = xa == xb;
  auto near_enough = [&](const ContactPair &c) {
    double w[4];
    return !exact || pair_distance(c, xa, w, nullptr) < inflate;
  };
  std::vector<std::vector<ContactPair>> local(thread_count());
#pragma omp parallel
  {
    auto &mine = local[thread_id()];
    std::vector<int> seen_tri(M.m, -1), seen_edge(ne, -1);  // an item found in several cells counts once
#pragma omp for schedule(static) nowait
    for (int v = 0; v < M.n; ++v) {
      const Box q = motion_box(&v, 1, xa, xb, inflate);
      (is_fixed(M, v) ? tri_moving : tri_all).query(q, [&](int t) {
        if (seen_tri[t] == v) return;
        seen_tri[t] = v;
        const int *f = M.faces + 3 * t;
        if (f[0] == v || f[1] == v || f[2] == v) return;
        if (is_fixed(M, v) && is_fixed(M, f[0]) && is_fixed(M, f[1]) && is_fixed(M, f[2])) return;
        const ContactPair c{0, {v, f[0], f[1], f[2]}};
        if (near_enough(c)) mine.push_back(c);
      });
    }
#pragma omp for schedule(static)
    for (int e = 0; e < ne; ++e) {
      if (!edge_moving[e]) continue;  // found from the moving edge's side
      const int a = M.edges[2 * e], b = M.edges[2 * e + 1];
      Box q = edg[e];
      q.lo.array() -= inflate;
      q.hi.array() += inflate;
      edge_all.query(q, [&](int o) {
        if (seen_edge[o] == e) return;
        seen_edge[o] = e;
        if (edge_moving[o] && o <= e) return;  // each pair once
        const int c = M.edges[2 * o], d = M.edges[2 * o + 1];
        if (a == c || a == d || b == c || b == d) return;
        const ContactPair cp{1, {a, b, c, d}};
        if (near_enough(cp)) mine.push_back(cp);
      });
    }
  }
  out.clear();  // in thread order: the same list for the same thread count
  for (auto &l : local) out.insert(out.end(), l.begin(), l.end());
}

double pair_distance(const ContactPair &c, const double *x, double w[4], Eigen::Vector3d *n) {
  const Vec3 x0 = at(x, c.v[0]), x1 = at(x, c.v[1]), x2 = at(x, c.v[2]), x3 = at(x, c.v[3]);
  if (c.kind == 0) {
    double bc[3];
    closest_on_triangle(x0, x1, x2, x3, bc);
    w[0] = 1; w[1] = -bc[0]; w[2] = -bc[1]; w[3] = -bc[2];
  } else {
    double s, t;
    closest_on_segments(x0, x1, x2, x3, &s, &t);
    w[0] = 1 - s; w[1] = s; w[2] = -(1 - t); w[3] = -t;
  }
  const Vec3 r = w[0] * x0 + w[1] * x1 + w[2] * x2 + w[3] * x3;
  const double d = r.norm();
  if (n) *n = d > 0 ? Vec3(r / d) : Vec3(0, 0, 1);
  return d;
}

double barrier(double d, double dhat, double kappa, double *db, double *d2b) {
  if (db) *db = 0.0;
  if (d2b) *d2b = 0.0;
  if (!(d > 0)) return std::numeric_limits<double>::infinity();
  if (d >= dhat) return 0.0;
  const double u = d - dhat, l = std::log(d / dhat);
  if (db) *db = -kappa * (2 * u * l + u * u / d);
  if (d2b) *d2b = -kappa * (2 * l + 4 * u / d - u * u / (d * d));
  return -kappa * u * u * l;
}

// Edge-edge mollifier (IPC, Li et al. 2020 §4.3): the distance of two nearly
// parallel edges is not smooth (its closest points jump along the edges), and
// two sheet layers pressed flat onto each other in a web have many such pairs:
// Newton stagnated there at a residual ~1e-4 N on the cat's webs. The pair's
// barrier is scaled by m(s), s = sin²θ of the edges' angle, m = (2 - s/ε)(s/ε)
// below ε and 1 above (C1); parallel edges then carry no barrier and the
// point-triangle pairs of the same layers hold them apart. ds: ∂s/∂x (12).
static double edge_mollifier(const ContactPair &c, const double *x, double ds[12], double *dm) {
  const Vec3 a = at(x, c.v[1]) - at(x, c.v[0]), b = at(x, c.v[3]) - at(x, c.v[2]);
  const double aa = a.squaredNorm(), bb = b.squaredNorm(), ab = a.dot(b);
  *dm = 0.0;
  if (!(aa > 0 && bb > 0)) return 1.0;
  const double s = 1.0 - ab * ab / (aa * bb);
  if (s >= kEdgeMollifierEps) return 1.0;
  const double q = s / kEdgeMollifierEps;
  *dm = 2.0 * (1.0 - q) / kEdgeMollifierEps;
  const Vec3 da = -2.0 * ab / (aa * bb) * b + 2.0 * ab * ab / (aa * aa * bb) * a;
  const Vec3 db = -2.0 * ab / (aa * bb) * a + 2.0 * ab * ab / (aa * bb * bb) * b;
  for (int r = 0; r < 3; ++r) {
    ds[r] = -da[r];
    ds[3 + r] = da[r];
    ds[6 + r] = -db[r];
    ds[9 + r] = db[r];
  }
  return (2.0 - q) * q;
}

BarrierSum self_contact_barrier(const std::vector<ContactPair> &pairs, const double *x, double dhat, double kappa,
                                std::vector<double> *g, std::vector<Eigen::Triplet<double, int>> *H,
                                const std::vector<int> *free_id) {
  BarrierSum out;
  const int np = (int)pairs.size();
  std::vector<double> dist(np), moll(np, 1.0);
  double e = 0.0, dmin = std::numeric_limits<double>::infinity();
  int active = 0;
#pragma omp parallel for reduction(+ : e, active) reduction(min : dmin) schedule(static)
  for (int k = 0; k < np; ++k) {
    double w[4], ds[12], dm;
    const double d = pair_distance(pairs[k], x, w, nullptr);
    dist[k] = d;
    dmin = std::min(dmin, d);
    if (d < dhat) {
      ++active;
      if (pairs[k].kind == 1) moll[k] = edge_mollifier(pairs[k], x, ds, &dm);
      // a pair at d <= 0 is a crossing whatever its angle: +inf stays +inf
      e += d > 0 ? moll[k] * barrier(d, dhat, kappa) : barrier(d, dhat, kappa);
    }
  }
  out.energy = e;
  out.active = active;
  out.min_distance = dmin;
  if (!std::isfinite(e) || (!g && !H)) return out;
  std::vector<int> act;  // the active pairs, in order: a deterministic sum
  for (int k = 0; k < np; ++k)
    if (dist[k] < dhat) act.push_back(k);
  const int na = (int)act.size();
  std::vector<double> W(4 * (size_t)na), N(3 * (size_t)na), DB(na), D2B(na), B(na), DM(na), DS(12 * (size_t)na);
#pragma omp parallel for schedule(static)
  for (int a = 0; a < na; ++a) {
    Vec3 n;
    pair_distance(pairs[act[a]], x, &W[4 * a], &n);
    B[a] = barrier(dist[act[a]], dhat, kappa, &DB[a], &D2B[a]);
    DM[a] = 0.0;
    if (pairs[act[a]].kind == 1) edge_mollifier(pairs[act[a]], x, &DS[12 * (size_t)a], &DM[a]);
    // the Gauss-Newton part of m b: m b'' (∇d)(∇d)ᵀ
    DB[a] *= moll[act[a]];
    D2B[a] *= moll[act[a]];
    for (int r = 0; r < 3; ++r) N[3 * a + r] = n[r];
  }
  if (g)
    for (int a = 0; a < na; ++a) {
      const ContactPair &c = pairs[act[a]];
      for (int i = 0; i < 4; ++i)
        for (int r = 0; r < 3; ++r) {
          double gi = DB[a] * W[4 * a + i] * N[3 * a + r];
          if (DM[a] != 0.0) gi += B[a] * DM[a] * DS[12 * (size_t)a + 3 * i + r];
          (*g)[3 * c.v[i] + r] += gi;
        }
    }
  if (H) append_hessian(pairs, act, W, N, D2B, *free_id, *H);
  return out;
}

double self_contact_step_bound(const std::vector<ContactPair> &pairs, const double *x, const double *dx,
                               double t_max) {
  double t = t_max;
  const int np = (int)pairs.size();
#pragma omp parallel
  {
    std::vector<double> xt;
#pragma omp for reduction(min : t) schedule(dynamic, 512)
    for (int k = 0; k < np; ++k)
      t = std::min(t, pair_step_bound(pairs[k], x, dx, t_max, xt, [](double d0) { return 0.1 * d0; }));
  }
  return t;
}

double self_contact_motion_bound(const SelfContactMesh &M, const double *xa, const double *xb, double dhat,
                                 std::vector<char> *blocked) {
  std::vector<ContactPair> pairs;
  self_contact_candidates(M, xa, xb, dhat, pairs);
  std::vector<double> dx((size_t)3 * M.n);
  for (size_t i = 0; i < dx.size(); ++i) dx[i] = xb[i] - xa[i];
  if (blocked) blocked->assign(M.n, 0);
  double t = 1.0;
  std::vector<double> xt;
  // the move may bring a pair into contact, not deep into the barrier
  auto floor = [dhat](double d0) { return 0.5 * std::min(d0, dhat); };
  for (const ContactPair &c : pairs) {
    const double tc = pair_step_bound(c, xa, dx.data(), 1.0, xt, floor);
    t = std::min(t, tc);
    if (tc < 1.0 && blocked)
      for (int i = 0; i < 4; ++i)
        if (at(dx.data(), c.v[i]).squaredNorm() > 0) (*blocked)[c.v[i]] = 1;
  }
  return t;
}

double self_contact_min_distance(const SelfContactMesh &M, const double *x, double radius, int *count) {
  std::vector<ContactPair> pairs;
  self_contact_candidates(M, x, x, radius, pairs);
  double dmin = std::numeric_limits<double>::infinity();
  int k = 0;
  for (const ContactPair &c : pairs) {
    double w[4];
    const double d = pair_distance(c, x, w, nullptr);
    if (d < radius) { ++k; dmin = std::min(dmin, d); }
  }
  if (count) *count = k;
  return dmin;
}

void SelfContactTerm::begin(int n, int m, const int *faces, const bool *fixed, const double *x0, double dhat,
                            double kappa) {
  on_ = dhat > 0 && kappa > 0;
  if (!on_) return;
  dhat_ = dhat;
  kappa_ = kappa;
  margin_ = dhat;
  build_self_contact_mesh(n, m, faces, fixed, mesh_);
  x_built_.assign(x0, x0 + 3 * (size_t)n);
  self_contact_candidates(mesh_, x0, x0, dhat_ + margin_, pairs_);
  reusable_ = true;
  zero_.assign(3 * (size_t)n, 0.0);
  select_near(x_built_, zero_, 0.0);
}

// The pairs that can come within d̂ on x + t dx, t <= alpha0: d(x) - alpha0 L < d̂.
void SelfContactTerm::select_near(const std::vector<double> &x, const std::vector<double> &dx, double alpha0) {
  const int np = (int)pairs_.size();
  std::vector<char> keep(np);
#pragma omp parallel for schedule(static)
  for (int k = 0; k < np; ++k) {
    double w[4];
    const double d = pair_distance(pairs_[k], x.data(), w, nullptr);
    keep[k] = d - alpha0 * relative_motion_bound(pairs_[k], dx.data()) < dhat_;
  }
  near_.clear();
  for (int k = 0; k < np; ++k)
    if (keep[k]) near_.push_back(pairs_[k]);
}

double SelfContactTerm::add(const std::vector<double> &x, std::vector<double> *g, const std::vector<int> *free_id,
                            int nfree3) {
  has_h_ = false;
  if (!on_) return 0.0;
  const Timer timer(time_barrier);
  trip_.clear();
  const BarrierSum b = self_contact_barrier(near_, x.data(), dhat_, kappa_, g, free_id ? &trip_ : nullptr, free_id);
  if (free_id) {  // an iterate (not a line-search trial): its figures count
    max_active = std::max(max_active, b.active);
    min_distance = std::min(min_distance, b.min_distance);
    if (!trip_.empty()) {
      H_.resize(nfree3, nfree3);
      H_.setFromTriplets(trip_.begin(), trip_.end());
      has_h_ = true;
    }
  }
  return b.energy;
}

// The candidates are a Verlet list: built with a margin beyond d̂, they hold
// every pair within d̂ as long as no vertex has moved, including the step
// swept now, more than half the margin since the build.
double SelfContactTerm::cap_step(const std::vector<double> &x, const std::vector<double> &dx, double alpha0) {
  if (!on_) return alpha0;
  double moved = 0.0, step = 0.0;
  auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < mesh_.n; ++i) {
    moved = std::max(moved, (at(x.data(), i) - at(x_built_.data(), i)).norm());
    step = std::max(step, alpha0 * at(dx.data(), i).norm());
  }
  if (!reusable_ || 2 * (moved + step) >= margin_) {
    if (2 * step < margin_) {
      x_built_ = x;
      self_contact_candidates(mesh_, x.data(), x.data(), dhat_ + margin_, pairs_);
      reusable_ = true;
    } else {  // a long step: the boxes it sweeps, for this step only
      xb_.resize(x.size());
      for (size_t i = 0; i < x.size(); ++i) xb_[i] = x[i] + alpha0 * dx[i];
      self_contact_candidates(mesh_, x.data(), xb_.data(), dhat_, pairs_);
      reusable_ = false;
    }
    ++rebuilds;
  }
  auto t1 = std::chrono::steady_clock::now();
  time_search += std::chrono::duration<double>(t1 - t0).count();
  const Timer timer(time_ccd);
  select_near(x, dx, alpha0);
  const double a = self_contact_step_bound(near_, x.data(), dx.data(), alpha0);
  if (a < alpha0) ++capped_steps;
  return a;
}

}  // namespace sheet
