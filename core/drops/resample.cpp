// Last-resort resampling of a drop whose mesh stays folded: the classical
// fallback of surface trackers (Müller 2009, "Fast and robust tracking of
// fluid surfaces"): when the explicit mesh degenerates, the surface is
// re-extracted from an inside/outside field. Not in the thesis (its remedy for
// a drop in mesh quality is the local η of §2.3.1, drops/fold_repair.cpp); a
// big merged drop running off the plate can keep a crumpled patch that the
// local repair leaves folded for many steps.
//
// Inside/outside: the generalized winding number w(p) = Σ Ω_f(p) / 4π of the
// drop's closed (possibly tangled) mesh, Ω_f the signed solid angle of face f
// seen from p (Van Oosterom & Strackee 1983). For a closed mesh w is an
// integer off the surface: 1 inside, 0 outside, 2 where a sheet has been
// pushed through the drop, -1 in a pocket turned inside out; {w > 1/2} is the
// liquid. Far clusters of faces are summed by their dipole term (the first
// order of Barill et al. 2018, "Fast winding numbers for soups and clouds"):
// the field only has to be right to within 1/2.
//
// Surface: marching tetrahedra on a regular grid over the drop's box + 2
// cells, every cube cut into the 6 tetrahedra around its (0,0,0)-(1,1,1)
// diagonal (the Kuhn triangulation: neighbouring cubes cut their common face
// along the same diagonal), so the zero set of the inside/outside labels is a
// closed, oriented 2-manifold; every edge of that triangulation joins a node
// p to p + d with d in {0,1}³ \ 0, so it has the id 7 node(p) + d - 1 and the
// vertices on it are shared by id (welded). A vertex sits where the segment
// of its grid edge crosses the old mesh at the crossing that takes w through
// 1/2 (on the old surface where it is clean); the midpoint where no such
// crossing is found. It takes the velocity of the old mesh there
// (barycentric in the crossed face; the nearest old vertex at a midpoint).
// Pockets of outside nodes not reached from the grid's border (cavities) are
// filled. The drop keeps its rest volume (the global volume correction
// restores the volume the resampling changed, in the next step).
// Units: mm, mm/s.
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <unordered_map>
#include <vector>

#include "drops/resample.h"

namespace drops {

using Eigen::Vector3d;

namespace {

// Signed solid angle of triangle (a, b, c) seen from the origin (Van Oosterom–Strackee).
inline double solid_angle(const Vector3d &a, const Vector3d &b, const Vector3d &c) {
  const double la = a.norm(), lb = b.norm(), lc = c.norm();
  const double num = a.dot(b.cross(c));
  const double den = la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb;
  return 2.0 * std::atan2(num, den);
}

// Faces bucketed into cubic clusters (by centroid); each cluster's area vector
// and centre for the dipole term of the far field.
struct WindingField {
  const RowMatX3d &V;
  const RowMatX3i &F;
  double cell;
  Vector3d lo;
  std::array<int, 3> dim{1, 1, 1};
  std::vector<int> off, face;                 // CSR: faces of cluster c
  std::vector<Vector3d> centre, area;         // per cluster: area-weighted centroid, Σ n_f A_f
  std::vector<double> radius;                 // per cluster: largest distance of a corner from the centre
  std::vector<int> nonempty;

  WindingField(const RowMatX3d &V_, const RowMatX3i &F_, double cell_) : V(V_), F(F_), cell(cell_) {
    const int m = int(F.rows());
    if (!(cell > 0) || m == 0) {  // exact: one cluster, never far
      cell = 0;
      off = {0, m};
      face.resize(m);
      for (int f = 0; f < m; ++f) face[f] = f;
      centre.assign(1, Vector3d::Zero());
      area.assign(1, Vector3d::Zero());
      radius.assign(1, std::numeric_limits<double>::infinity());
      nonempty = {0};
      return;
    }
    lo = V.colwise().minCoeff().transpose();
    const Vector3d hi = V.colwise().maxCoeff().transpose();
    for (int k = 0; k < 3; ++k) dim[k] = std::max(1, int(std::ceil((hi[k] - lo[k]) / cell)) + 1);
    const long nc = long(dim[0]) * dim[1] * dim[2];
    std::vector<int> of(m);
    std::vector<int> count(nc + 1, 0);
    for (int f = 0; f < m; ++f) {
      const Vector3d c = (V.row(F(f, 0)) + V.row(F(f, 1)) + V.row(F(f, 2))).transpose() / 3.0;
      int idx[3];
      for (int k = 0; k < 3; ++k) idx[k] = std::clamp(int((c[k] - lo[k]) / cell), 0, dim[k] - 1);
      of[f] = int((long(idx[2]) * dim[1] + idx[1]) * dim[0] + idx[0]);
      ++count[of[f] + 1];
    }
    off.assign(nc + 1, 0);
    for (long c = 0; c < nc; ++c) off[c + 1] = off[c] + count[c + 1];
    face.resize(m);
    std::vector<int> fill(off.begin(), off.end() - 1);
    for (int f = 0; f < m; ++f) face[fill[of[f]]++] = f;
    centre.assign(nc, Vector3d::Zero());
    area.assign(nc, Vector3d::Zero());
    radius.assign(nc, 0.0);
    for (long c = 0; c < nc; ++c) {
      if (off[c] == off[c + 1]) continue;
      nonempty.push_back(int(c));
      double wsum = 0;
      Vector3d cc = Vector3d::Zero();
      for (int q = off[c]; q < off[c + 1]; ++q) {
        const int f = face[q];
        const Vector3d a = V.row(F(f, 0)), b = V.row(F(f, 1)), d = V.row(F(f, 2));
        const Vector3d n2 = (b - a).cross(d - a);
        area[c] += 0.5 * n2;
        const double w = 0.5 * n2.norm() + 1e-300;
        cc += w * (a + b + d) / 3.0;
        wsum += w;
      }
      centre[c] = cc / wsum;
      for (int q = off[c]; q < off[c + 1]; ++q)
        for (int k = 0; k < 3; ++k)
          radius[c] = std::max(radius[c], (Vector3d(V.row(F(face[q], k))) - centre[c]).norm());
    }
  }

  double operator()(const Vector3d &p) const {
    double s = 0;
    for (int c : nonempty) {
      const Vector3d r = centre[c] - p;
      const double d = r.norm();
      if (d > 3.0 * radius[c]) {  // far: dipole term, Ω ≈ A·r / |r|³
        s += area[c].dot(r) / (d * d * d);
        continue;
      }
      for (int q = off[c]; q < off[c + 1]; ++q) {
        const int f = face[q];
        s += solid_angle(Vector3d(V.row(F(f, 0))) - p, Vector3d(V.row(F(f, 1))) - p, Vector3d(V.row(F(f, 2))) - p);
      }
    }
    return s / (4.0 * M_PI);
  }
};

// Segment–triangle crossing (Möller–Trumbore): parameter t in [0,1] along p->q,
// barycentric (u, v) of corners 1, 2; false when the segment misses the face.
inline bool segment_face(const Vector3d &p, const Vector3d &q, const Vector3d &a, const Vector3d &b,
                         const Vector3d &c, double &t, double &u, double &v) {
  const Vector3d d = q - p, e1 = b - a, e2 = c - a;
  const Vector3d h = d.cross(e2);
  const double det = e1.dot(h);
  if (std::abs(det) < 1e-300) return false;
  const double inv = 1.0 / det;
  const Vector3d s = p - a;
  u = s.dot(h) * inv;
  if (u < 0 || u > 1) return false;
  const Vector3d qv = s.cross(e1);
  v = d.dot(qv) * inv;
  if (v < 0 || u + v > 1) return false;
  t = e2.dot(qv) * inv;
  return t >= 0 && t <= 1;
}

// The 6 tetrahedra of a cube around its (0,0,0)-(1,1,1) diagonal: corner ids
// x + 2y + 4z; tet = {0, e_a, e_a + e_b, 7} for each order (a, b) of two axes.
constexpr int kTets[6][4] = {{0, 1, 3, 7}, {0, 1, 5, 7}, {0, 2, 3, 7}, {0, 2, 6, 7}, {0, 4, 5, 7}, {0, 4, 6, 7}};

struct Resampled {
  std::vector<Vector3d> X, U;
  std::vector<std::array<int, 3>> T;
  int grid_nodes = 0;
};

// One drop (faces Fd on the positions V, velocities vel) resampled at
// spacing s, step by step: the drop's own vertices, the grid, inside/outside
// labels (winding numbers, cavities filled), the old faces bucketed for the
// edge crossings, then marching tetrahedra with vertices welded by grid edge.
class DropResampler {
 public:
  DropResampler(const RowMatX3d &V, const RowMatX3d &vel, const RowMatX3i &Fd, double s) : s_(s) {
    local_copy(V, vel, Fd);
    size_grid();
  }

  Resampled run() {
    out_.grid_nodes = int(N_);
    label_nodes();
    fill_cavities();
    bucket_faces();
    march_tetrahedra();
    return std::move(out_);
  }

 private:
  long node(int i, int j, int k) const { return (long(k) * n_[1] + j) * n_[0] + i; }
  void ijk(long id, int &i, int &j, int &k) const {
    i = int(id % n_[0]);
    j = int((id / n_[0]) % n_[1]);
    k = int(id / (long(n_[0]) * n_[1]));
  }
  Vector3d pos(long id) const {
    int i, j, k;
    ijk(id, i, j, k);
    return Vector3d(o_[0] + i * s_, o_[1] + j * s_, o_[2] + k * s_);
  }
  bool on_border(int i, int j, int k) const {
    return i == 0 || j == 0 || k == 0 || i == n_[0] - 1 || j == n_[1] - 1 || k == n_[2] - 1;
  }
  int bidx(const Vector3d &p, int k) const { return std::clamp(int((p[k] - o_[k]) / bc_), 0, nb_[k] - 1); }
  const std::vector<int> &bucket(int x, int y, int z) const { return bucket_[(long(z) * nb_[1] + y) * nb_[0] + x]; }

  // The drop's vertices P, velocities W and faces Fl in local numbering.
  void local_copy(const RowMatX3d &V, const RowMatX3d &vel, const RowMatX3i &Fd) {
    std::vector<int> vid;  // the drop's vertices
    for (int f = 0; f < Fd.rows(); ++f)
      for (int k = 0; k < 3; ++k) vid.push_back(Fd(f, k));
    std::sort(vid.begin(), vid.end());
    vid.erase(std::unique(vid.begin(), vid.end()), vid.end());
    std::unordered_map<int, int> local;
    for (size_t i = 0; i < vid.size(); ++i) local[vid[i]] = int(i);
    P_.resize(vid.size(), 3);
    W_.resize(vid.size(), 3);
    for (size_t i = 0; i < vid.size(); ++i) {
      P_.row(i) = V.row(vid[i]);
      W_.row(i) = vel.row(vid[i]);
    }
    Fl_.resize(Fd.rows(), 3);
    for (int f = 0; f < Fd.rows(); ++f)
      for (int k = 0; k < 3; ++k) Fl_(f, k) = local[Fd(f, k)];
  }

  // The grid over the drop's box + 2 cells, at most ~4M nodes (a drop spread
  // over a long streak gets a coarser spacing).
  void size_grid() {
    const Vector3d lo0 = P_.colwise().minCoeff().transpose(), hi0 = P_.colwise().maxCoeff().transpose();
    for (;;) {
      double nodes = 1;
      for (int k = 0; k < 3; ++k) nodes *= std::ceil((hi0[k] - lo0[k]) / s_) + 5;
      if (nodes <= 4e6) break;
      s_ *= 1.25;
    }
    o_ = lo0 - Vector3d::Constant(2 * s_);
    for (int k = 0; k < 3; ++k) n_[k] = int(std::ceil((hi0[k] - lo0[k]) / s_)) + 5;
    N_ = long(n_[0]) * n_[1] * n_[2];
  }

  // winding numbers at the nodes (clusters of 4 cells); the border is outside
  void label_nodes() {
    WindingField wf(P_, Fl_, 4 * s_);
    w_.assign(N_, 0.0);
#pragma omp parallel for schedule(dynamic, 256)
    for (long id = 0; id < N_; ++id) {
      int i, j, k;
      ijk(id, i, j, k);
      if (on_border(i, j, k)) continue;  // border: outside
      w_[id] = wf(pos(id));
    }
    in_.resize(N_);
    for (long id = 0; id < N_; ++id) in_[id] = w_[id] > 0.5;
  }

  // cavities: outside nodes not reached from the border (6-neighbours) are filled
  void fill_cavities() {
    std::vector<char> seen(N_, 0);
    std::vector<long> stack;
    for (long id = 0; id < N_; ++id) {
      int i, j, k;
      ijk(id, i, j, k);
      if (on_border(i, j, k) && !in_[id]) {
        seen[id] = 1;
        stack.push_back(id);
      }
    }
    while (!stack.empty()) {
      const long id = stack.back();
      stack.pop_back();
      int i, j, k;
      ijk(id, i, j, k);
      const int di[6][3] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
      for (auto &d : di) {
        const int a = i + d[0], b = j + d[1], c = k + d[2];
        if (a < 0 || b < 0 || c < 0 || a >= n_[0] || b >= n_[1] || c >= n_[2]) continue;
        const long q = node(a, b, c);
        if (in_[q] || seen[q]) continue;
        seen[q] = 1;
        stack.push_back(q);
      }
    }
    for (long id = 0; id < N_; ++id)
      if (!in_[id] && !seen[id]) in_[id] = 1;
  }

  // faces bucketed by box overlap into cells of 2 s for the edge crossings
  void bucket_faces() {
    bc_ = 2 * s_;
    for (int k = 0; k < 3; ++k) nb_[k] = int(std::ceil(n_[k] * s_ / bc_)) + 1;
    bucket_.assign(long(nb_[0]) * nb_[1] * nb_[2], {});
    for (int f = 0; f < Fl_.rows(); ++f) {
      Vector3d a = P_.row(Fl_(f, 0)), b = P_.row(Fl_(f, 0));
      for (int k = 1; k < 3; ++k) {
        a = a.cwiseMin(Vector3d(P_.row(Fl_(f, k))));
        b = b.cwiseMax(Vector3d(P_.row(Fl_(f, k))));
      }
      for (int z = bidx(a, 2); z <= bidx(b, 2); ++z)
        for (int y = bidx(a, 1); y <= bidx(b, 1); ++y)
          for (int x = bidx(a, 0); x <= bidx(b, 0); ++x) bucket_[(long(z) * nb_[1] + y) * nb_[0] + x].push_back(f);
    }
  }

  // vertex (position, velocity) on the grid edge from an inside node pi to an
  // outside node po: where it crosses the old mesh taking w through 1/2
  std::pair<Vector3d, Vector3d> edge_vertex(long pi, long po) const {
    const Vector3d a = pos(pi), b = pos(po);
    std::vector<int> cand;
    const Vector3d lo = a.cwiseMin(b), hi = a.cwiseMax(b);
    for (int z = bidx(lo, 2); z <= bidx(hi, 2); ++z)
      for (int y = bidx(lo, 1); y <= bidx(hi, 1); ++y)
        for (int x = bidx(lo, 0); x <= bidx(hi, 0); ++x)
          for (int f : bucket(x, y, z)) cand.push_back(f);
    std::sort(cand.begin(), cand.end());
    cand.erase(std::unique(cand.begin(), cand.end()), cand.end());
    struct Hit {
      double t, u, v;
      int f, sign;
    };
    std::vector<Hit> hits;
    for (int f : cand) {
      const Vector3d A = P_.row(Fl_(f, 0)), B = P_.row(Fl_(f, 1)), C = P_.row(Fl_(f, 2));
      double t, u, v;
      if (!segment_face(a, b, A, B, C, t, u, v)) continue;
      const double dn = (B - A).cross(C - A).dot(b - a);
      hits.push_back({t, u, v, f, dn > 0 ? 1 : -1});  // leaving through an outward face: w - 1
    }
    std::sort(hits.begin(), hits.end(), [](const Hit &p, const Hit &q) { return p.t < q.t; });
    double ww = std::round(w_[pi]) > 0.5 ? std::round(w_[pi]) : 1.0;
    for (const Hit &h : hits) {
      const double next = ww - h.sign;
      if (ww > 0.5 && next < 0.5) {
        const double t = std::clamp(h.t, 0.05, 0.95);
        const Vector3d u = (1 - h.u - h.v) * Vector3d(W_.row(Fl_(h.f, 0))) + h.u * Vector3d(W_.row(Fl_(h.f, 1))) +
                           h.v * Vector3d(W_.row(Fl_(h.f, 2)));
        return std::make_pair(Vector3d(a + t * (b - a)), u);
      }
      ww = next;
    }
    // no crossing takes w through 1/2 (a cavity filled, a node right on a sheet): the midpoint
    // and the nearest old vertex's velocity
    const Vector3d x = 0.5 * (a + b);
    int best = 0;
    double bd = std::numeric_limits<double>::infinity();
    for (int i = 0; i < P_.rows(); ++i) {
      const double d = (Vector3d(P_.row(i)) - x).squaredNorm();
      if (d < bd) bd = d, best = i;
    }
    return std::make_pair(x, Vector3d(W_.row(best)));
  }

  // The output vertex on the grid edge p-q (one node inside; p + d = q or
  // q + d = p), welded by the edge's id.
  int vertex(long p, long q) {
    const long a = std::min(p, q), b = std::max(p, q);
    const long dx = (b % n_[0]) - (a % n_[0]), dy = ((b / n_[0]) % n_[1]) - ((a / n_[0]) % n_[1]),
               dz = b / (long(n_[0]) * n_[1]) - a / (long(n_[0]) * n_[1]);
    const long key = 7 * a + (dx + 2 * dy + 4 * dz) - 1;
    auto it = vert_of_edge_.find(key);
    if (it != vert_of_edge_.end()) return it->second;
    auto xu = in_[p] ? edge_vertex(p, q) : edge_vertex(q, p);
    out_.X.push_back(xu.first);
    out_.U.push_back(xu.second);
    return vert_of_edge_[key] = int(out_.X.size()) - 1;
  }

  // The triangles of one tetrahedron t (grid corners g in cell units) cut by
  // the inside/outside labels, oriented outwards.
  void cut_tetrahedron(const long t[4], const Vector3d g[4]) {
    std::vector<int> I, O;
    for (int q = 0; q < 4; ++q) (in_[t[q]] ? I : O).push_back(q);
    if (I.empty() || O.empty()) return;
    Vector3d ci = Vector3d::Zero(), co = Vector3d::Zero();
    for (int q : I) ci += g[q];
    for (int q : O) co += g[q];
    const Vector3d out_dir = co / double(O.size()) - ci / double(I.size());
    auto emit = [&](std::array<std::pair<int, int>, 3> e) {
      Vector3d m[3];
      for (int r = 0; r < 3; ++r) m[r] = 0.5 * (g[e[r].first] + g[e[r].second]);
      if ((m[1] - m[0]).cross(m[2] - m[0]).dot(out_dir) < 0) std::swap(e[1], e[2]);
      std::array<int, 3> tri;
      for (int r = 0; r < 3; ++r) tri[r] = vertex(t[e[r].first], t[e[r].second]);
      out_.T.push_back(tri);
    };
    if (I.size() == 1 || O.size() == 1) {
      const int apex = I.size() == 1 ? I[0] : O[0];
      const std::vector<int> &rest = I.size() == 1 ? O : I;
      emit({std::make_pair(apex, rest[0]), std::make_pair(apex, rest[1]), std::make_pair(apex, rest[2])});
    } else {  // 2-2: the quad ik, il, jl, jk
      const int a = I[0], b = I[1], p = O[0], q = O[1];
      emit({std::make_pair(a, p), std::make_pair(a, q), std::make_pair(b, q)});
      emit({std::make_pair(a, p), std::make_pair(b, q), std::make_pair(b, p)});
    }
  }

  void march_tetrahedra() {
    for (int k = 0; k + 1 < n_[2]; ++k)
      for (int j = 0; j + 1 < n_[1]; ++j)
        for (int i = 0; i + 1 < n_[0]; ++i) {
          long c[8];
          int nin = 0;
          for (int b = 0; b < 8; ++b) {
            c[b] = node(i + (b & 1), j + ((b >> 1) & 1), k + ((b >> 2) & 1));
            nin += in_[c[b]];
          }
          if (nin == 0 || nin == 8) continue;
          for (const auto &tet : kTets) {
            long t[4];
            Vector3d g[4];  // corners in grid units: the orientation is decided on the midpoints
            for (int q = 0; q < 4; ++q) {
              t[q] = c[tet[q]];
              g[q] = Vector3d(tet[q] & 1, (tet[q] >> 1) & 1, (tet[q] >> 2) & 1);
            }
            cut_tetrahedron(t, g);
          }
        }
  }

  double s_;
  RowMatX3d P_, W_;
  RowMatX3i Fl_;
  Vector3d o_;
  int n_[3];
  long N_ = 0;
  std::vector<double> w_;
  std::vector<char> in_;
  double bc_ = 0;
  int nb_[3];
  std::vector<std::vector<int>> bucket_;
  std::unordered_map<long, int> vert_of_edge_;
  Resampled out_;
};

Resampled resample_one(const RowMatX3d &V, const RowMatX3d &vel, const RowMatX3i &Fd, double s) {
  return DropResampler(V, vel, Fd, s).run();
}


}  // namespace

Eigen::VectorXd winding_numbers(const RowMatX3d &V, const RowMatX3i &F, const RowMatX3d &X, double cluster) {
  WindingField wf(V, F, cluster);
  Eigen::VectorXd w(X.rows());
#pragma omp parallel for schedule(dynamic, 64)
  for (Eigen::Index i = 0; i < X.rows(); ++i) w[i] = wf(Vector3d(X.row(i)));
  return w;
}

ResampleStats resample_drops(DropMesh &mesh, const std::vector<int> &which, double spacing) {
  ResampleStats st;
  if (!(spacing > 0)) throw std::invalid_argument("drop_resample: spacing must be > 0");
  const int n = mesh.n_vertices(), m = mesh.n_faces();
  std::vector<char> pick(mesh.n_drops, 0);
  for (int d : which)
    if (d >= 0 && d < mesh.n_drops) pick[d] = 1;
  for (int i = 0; i < n; ++i)
    if (mesh.attached[i] && mesh.drop_of_vertex[i] >= 0) pick[mesh.drop_of_vertex[i]] = 0;
  const std::vector<double> vol0 = drop_volumes(mesh);
  std::vector<Resampled> parts;
  std::vector<int> part_drop;
  for (int d = 0; d < mesh.n_drops; ++d) {
    if (!pick[d]) continue;
    std::vector<int> fs;
    for (int f = 0; f < m; ++f)
      if (mesh.drop_of_vertex[mesh.F(f, 0)] == d) fs.push_back(f);
    RowMatX3i Fd(fs.size(), 3);
    for (size_t q = 0; q < fs.size(); ++q) Fd.row(q) = mesh.F.row(fs[q]);
    Resampled r = resample_one(mesh.V, mesh.vel, Fd, spacing);
    if (r.T.empty()) continue;  // nothing inside (a drop thinner than the grid): left as it is
    st.faces_before += int(fs.size());
    st.faces_after += int(r.T.size());
    st.grid_nodes += r.grid_nodes;
    st.volume_before += vol0[d];
    parts.push_back(std::move(r));
    part_drop.push_back(d);
    ++st.drops;
  }
  if (parts.empty()) return st;
  std::vector<char> gone(mesh.n_drops, 0);
  for (int d : part_drop) gone[d] = 1;
  // kept vertices and faces, then the new ones
  std::vector<int> idx(n, -1), origin;
  int nv = 0;
  for (int i = 0; i < n; ++i)
    if (mesh.drop_of_vertex[i] < 0 || !gone[mesh.drop_of_vertex[i]]) idx[i] = nv++;
  int added = 0, added_f = 0;
  for (const auto &r : parts) added += int(r.X.size()), added_f += int(r.T.size());
  RowMatX3d V(nv + added, 3), U(nv + added, 3), SN = RowMatX3d::Zero(nv + added, 3),
      SV = RowMatX3d::Zero(nv + added, 3);
  std::vector<char> att(nv + added, 0);
  origin.assign(nv + added, -1);
  for (int i = 0; i < n; ++i) {
    const int j = idx[i];
    if (j < 0) continue;
    V.row(j) = mesh.V.row(i);
    U.row(j) = mesh.vel.row(i);
    SN.row(j) = mesh.solid_normal.row(i);
    SV.row(j) = mesh.solid_velocity.row(i);
    att[j] = mesh.attached[i];
    origin[j] = mesh.drop_of_vertex[i];
  }
  int kept_f = 0;
  for (int f = 0; f < m; ++f)
    if (!gone[mesh.drop_of_vertex[mesh.F(f, 0)]]) ++kept_f;
  RowMatX3i F(kept_f + added_f, 3);
  int r = 0;
  for (int f = 0; f < m; ++f)
    if (!gone[mesh.drop_of_vertex[mesh.F(f, 0)]]) {
      for (int k = 0; k < 3; ++k) F(r, k) = idx[mesh.F(f, k)];
      ++r;
    }
  int base = nv;
  for (size_t p = 0; p < parts.size(); ++p) {
    const auto &R = parts[p];
    for (size_t i = 0; i < R.X.size(); ++i) {
      V.row(base + i) = R.X[i];
      U.row(base + i) = R.U[i];
      origin[base + i] = part_drop[p];
    }
    for (const auto &t : R.T) {
      for (int k = 0; k < 3; ++k) F(r, k) = base + t[k];
      ++r;
    }
    base += int(R.X.size());
  }
  const std::vector<double> old_rest = mesh.rest_volume;
  mesh.V = V;
  mesh.vel = U;
  mesh.solid_normal = SN;
  mesh.solid_velocity = SV;
  mesh.attached = att;
  mesh.F = F;
  mesh.update_components();
  // Rest volumes follow the drops (new order); a resampled drop that came out in
  // several pieces shares its own in proportion to their volumes.
  std::vector<int> parent;
  const std::vector<double> vol = inherit_rest_volumes(mesh, origin, old_rest, parent);
  for (int d = 0; d < mesh.n_drops; ++d)
    if (parent[d] >= 0 && parent[d] < int(gone.size()) && gone[parent[d]]) st.volume_after += vol[d];
  return st;
}

}  // namespace drops
