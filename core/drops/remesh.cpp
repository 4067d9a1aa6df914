// Remeshing of the drop mesh (thesis §2.4.1) with the pinch-off splitting of
// §2.4.2 inside its short-edge removal (drops/remesh.h).
//
// Working form: faces as index triples with an alive flag and, per vertex, the
// list of its incident faces. Valences on a drop mesh are ~6, so edge queries
// (faces of an edge, common neighbours) are short list scans; vertices and
// faces are only marked dead during the pass and compacted at the end.
#include <algorithm>
#include <array>
#include <cmath>
#include <deque>
#include <queue>
#include <unordered_map>
#include <vector>

#include "drops/remesh.h"

namespace drops {

using Eigen::Vector3d;

namespace {

struct HeapEdge {
  double key;
  int a, b;
};
struct MinOrder {
  bool operator()(const HeapEdge &x, const HeapEdge &y) const { return x.key > y.key; }
};
struct MaxOrder {
  bool operator()(const HeapEdge &x, const HeapEdge &y) const { return x.key < y.key; }
};

class Remesher {
 public:
  Remesher(DropMesh &m, const RemeshParams &p) : mesh_(m), p_(p) {
    const int n = m.n_vertices();
    X_.resize(n);
    U_.resize(n);
    SN_.resize(n);
    SV_.resize(n);
    for (int i = 0; i < n; ++i) {
      X_[i] = m.V.row(i);
      U_[i] = m.vel.row(i);
      SN_[i] = m.solid_normal.row(i);
      SV_[i] = m.solid_velocity.row(i);
    }
    att_.assign(m.attached.begin(), m.attached.end());
    origin_ = m.drop_of_vertex;
    alive_v_.assign(n, 1);
    F_.resize(m.n_faces());
    // The per-vertex face lists are kept between calls (one pool per thread):
    // their capacity survives, so a step allocates nothing here (25k small
    // allocations were a third of the pass at 50k faces).
    vf_.swap(vf_pool());
    if (int(vf_.size()) < n) vf_.resize(n);
    for (int i = 0; i < n; ++i) vf_[i].clear();
    vf_.resize(n);
    for (int f = 0; f < m.n_faces(); ++f) {
      F_[f] = {m.F(f, 0), m.F(f, 1), m.F(f, 2)};
      for (int k = 0; k < 3; ++k) vf_[F_[f][k]].push_back(f);
    }
    alive_f_.assign(F_.size(), 1);
    // Contact points (§2.3.3): attached vertices with a free neighbour.
    contact_.assign(n, 0);
    for (size_t f = 0; f < F_.size(); ++f) {
      const auto &t = F_[f];
      const int na = att_[t[0]] + att_[t[1]] + att_[t[2]];
      if (na == 0 || na == 3) continue;
      for (int k = 0; k < 3; ++k)
        if (att_[t[k]]) contact_[t[k]] = 1;
    }
  }

  ~Remesher() { vf_.swap(vf_pool()); }

  RemeshStats run() {
    st_.drops_before = mesh_.n_drops;
    // Bound the work of one pass: at most doubling the mesh by splits, and a
    // few operations per face overall. A spike (one vertex thrown far out)
    // would otherwise be split forever: each split leaves a long edge to it.
    split_cap_ = std::max(64, int(F_.size()));
    if (p_.max_operations <= 0) p_.max_operations = 8 * int(F_.size()) + 1000;
    collapse_short_edges();
    split_long_edges();
    if (p_.flips) flip_non_delaunay();
    remove_fragments();
    compact();
    return st_;
  }

 private:
  DropMesh &mesh_;
  RemeshParams p_;
  RemeshStats st_;
  std::vector<Vector3d> X_, U_, SN_, SV_;
  std::vector<char> att_, contact_, alive_v_, alive_f_;
  std::vector<int> origin_;
  std::vector<std::array<int, 3>> F_;
  std::vector<std::vector<int>> vf_;
  static std::vector<std::vector<int>> &vf_pool() {
    static thread_local std::vector<std::vector<int>> pool;
    return pool;
  }
  int ops_ = 0;
  int split_cap_ = 0;

  // 2 contact point, 1 attached (contact patch), 0 free: a collapse keeps the
  // higher class where it is, so the contact line and patch stay on the solid.
  int cls(int v) const { return contact_[v] ? 2 : (att_[v] ? 1 : 0); }

  double weight(int a, int b) const {
    return (att_[a] && att_[b] && !(contact_[a] && contact_[b])) ? p_.patch_weight : 1.0;
  }
  double wlen(int a, int b) const { return weight(a, b) * (X_[a] - X_[b]).norm(); }

  // Faces containing both a and b.
  void edge_faces(int a, int b, std::vector<int> &out) const {
    out.clear();
    for (int f : vf_[a]) {
      const auto &t = F_[f];
      if (t[0] == b || t[1] == b || t[2] == b) out.push_back(f);
    }
  }
  static int third(const std::array<int, 3> &t, int a, int b) {
    for (int k = 0; k < 3; ++k)
      if (t[k] != a && t[k] != b) return t[k];
    return -1;
  }
  void neighbours(int a, std::vector<int> &out) const {
    out.clear();
    for (int f : vf_[a])
      for (int k = 0; k < 3; ++k)
        if (F_[f][k] != a) out.push_back(F_[f][k]);
    std::sort(out.begin(), out.end());
    out.erase(std::unique(out.begin(), out.end()), out.end());
  }
  Vector3d normal(const std::array<int, 3> &t) const {
    return (X_[t[1]] - X_[t[0]]).cross(X_[t[2]] - X_[t[0]]);
  }
  static void remove_face(std::vector<int> &list, int f) {
    auto it = std::find(list.begin(), list.end(), f);
    if (it != list.end()) {
      *it = list.back();
      list.pop_back();
    }
  }
  int new_vertex_copy(int v) {
    X_.push_back(X_[v]);
    U_.push_back(U_[v]);
    SN_.push_back(SN_[v]);
    SV_.push_back(SV_[v]);
    att_.push_back(att_[v]);
    contact_.push_back(contact_[v]);
    alive_v_.push_back(1);
    origin_.push_back(origin_[v]);
    vf_.emplace_back();
    return int(X_.size()) - 1;
  }
  int new_face(int a, int b, int c) {
    F_.push_back({a, b, c});
    alive_f_.push_back(1);
    const int f = int(F_.size()) - 1;
    vf_[a].push_back(f);
    vf_[b].push_back(f);
    vf_[c].push_back(f);
    return f;
  }

  // ---------------------------------------------------------------- collapse
  std::priority_queue<HeapEdge, std::vector<HeapEdge>, MinOrder> minheap_;

  void push_short_around(int v) {
    std::vector<int> nb;
    neighbours(v, nb);
    for (int u : nb) {
      const double l = wlen(v, u);
      if (l < p_.l_min) minheap_.push({l, std::min(u, v), std::max(u, v)});
    }
  }

  void collapse_short_edges() {
    for (size_t f = 0; f < F_.size(); ++f)
      for (int k = 0; k < 3; ++k) {
        const int a = F_[f][k], b = F_[f][(k + 1) % 3];
        if (a > b) continue;  // each interior edge once (the other face has b -> a)
        const double l = wlen(a, b);
        if (l < p_.l_min) minheap_.push({l, a, b});
      }
    std::vector<int> ef;
    while (!minheap_.empty()) {
      if (ops_ >= p_.max_operations) {
        st_.capped = true;
        break;
      }
      const HeapEdge e = minheap_.top();
      minheap_.pop();
      if (!alive_v_[e.a] || !alive_v_[e.b]) continue;
      edge_faces(e.a, e.b, ef);
      if (ef.empty()) continue;
      const double l = wlen(e.a, e.b);
      if (l >= p_.l_min) continue;
      if (std::abs(l - e.key) > 1e-12 * (1 + l)) {  // stale key: re-queue at its current length
        minheap_.push({l, e.a, e.b});
        continue;
      }
      try_collapse(e.a, e.b, ef);
    }
  }

  // Isolated tetrahedron a, b, c, d (every vertex of valence 3 and the
  // neighbours closed among themselves): Fig 2.11b, the whole component goes.
  bool is_tetrahedron(int a, const std::vector<int> &na) const {
    if (na.size() != 3) return false;
    std::vector<int> q;
    for (int v : na) {
      neighbours(v, q);
      if (q.size() != 3) return false;
      for (int u : q)
        if (u != a && std::find(na.begin(), na.end(), u) == na.end()) return false;
    }
    return true;
  }

  void delete_component_of(int a, const std::vector<int> &na) {
    // volume of the tetrahedron from its four faces (divergence theorem)
    std::vector<int> faces(vf_[a]);
    for (int v : na)
      for (int f : vf_[v])
        if (std::find(faces.begin(), faces.end(), f) == faces.end()) faces.push_back(f);
    double vol = 0;
    for (int f : faces) {
      const auto &t = F_[f];
      vol += X_[t[0]].dot(X_[t[1]].cross(X_[t[2]])) / 6.0;
      alive_f_[f] = 0;
    }
    st_.volume_removed += std::abs(vol);
    alive_v_[a] = 0;
    vf_[a].clear();
    for (int v : na) {
      alive_v_[v] = 0;
      vf_[v].clear();
    }
    ++st_.tetrahedra_removed;
  }

  void try_collapse(int a, int b, const std::vector<int> &ef) {
    if (ef.size() != 2) {
      ++st_.refused_collapses;
      return;
    }
    std::vector<int> na, nb, common;
    neighbours(a, na);
    neighbours(b, nb);
    if (is_tetrahedron(a, na)) {
      delete_component_of(a, na);
      ++ops_;
      return;
    }
    const int f1 = ef[0], f2 = ef[1];
    const int c = third(F_[f1], a, b), d = third(F_[f2], a, b);
    std::set_intersection(na.begin(), na.end(), nb.begin(), nb.end(), std::back_inserter(common));
    for (int e : common) {
      if (e == c || e == d) continue;
      // A third common neighbour: collapsing would join a and e by two edges (a neck).
      if (p_.split_necks && cut_neck(a, b, e, f1, f2)) {
        ++ops_;
        return;
      }
      ++st_.refused_collapses;
      return;
    }
    std::vector<int> nc, nd;
    neighbours(c, nc);
    neighbours(d, nd);
    if (nc.size() <= 3 || nd.size() <= 3 || na.size() + nb.size() < 7) {
      ++st_.refused_collapses;
      return;
    }
    // Keeper: the higher class stays where it is (contact line protected);
    // equal classes meet at the midpoint.
    int keep = a, gone = b;
    if (cls(b) > cls(a)) std::swap(keep, gone);
    const bool same = cls(a) == cls(b);
    const Vector3d p = same ? Vector3d(0.5 * (X_[a] + X_[b])) : X_[keep];
    // Geometry: no incident face may turn over, no new edge may exceed l_max.
    // A sliver (left by a Boolean cut) has no trustworthy normal of its own:
    // it is compared with the area-weighted normal of the whole neighbourhood.
    Vector3d nref = Vector3d::Zero();
    for (int v : {a, b})
      for (int f : vf_[v]) nref += normal(F_[f]);
    const double sliver = 1e-4 * p_.l_min * p_.l_min;
    for (int v : {a, b})
      for (int f : vf_[v]) {
        if (f == f1 || f == f2) continue;
        std::array<int, 3> t = F_[f];
        const Vector3d nf = normal(t);
        const Vector3d n0 = nf.norm() > sliver ? nf : nref;
        Vector3d q[3];
        for (int k = 0; k < 3; ++k) q[k] = (t[k] == a || t[k] == b) ? p : X_[t[k]];
        const Vector3d n1 = (q[1] - q[0]).cross(q[2] - q[0]);
        if (!(n1.dot(n0) > 0.05 * n0.norm() * n1.norm())) {
          ++st_.refused_collapses;
          return;
        }
      }
    const int keep_cls = std::max(cls(a), cls(b));
    for (int u : na) {
      if (u == b) continue;
      const double w = (keep_cls >= 1 && att_[u] && !(keep_cls == 2 && contact_[u])) ? p_.patch_weight : 1.0;
      if (w * (p - X_[u]).norm() > p_.l_max) {
        ++st_.refused_collapses;
        return;
      }
    }
    for (int u : nb) {
      if (u == a) continue;
      const double w = (keep_cls >= 1 && att_[u] && !(keep_cls == 2 && contact_[u])) ? p_.patch_weight : 1.0;
      if (w * (p - X_[u]).norm() > p_.l_max) {
        ++st_.refused_collapses;
        return;
      }
    }
    // Apply: the two faces of the edge go, `gone` is renamed `keep` elsewhere.
    for (int f : {f1, f2}) {
      alive_f_[f] = 0;
      for (int k = 0; k < 3; ++k) remove_face(vf_[F_[f][k]], f);
    }
    for (int f : vf_[gone]) {
      for (int k = 0; k < 3; ++k)
        if (F_[f][k] == gone) F_[f][k] = keep;
      vf_[keep].push_back(f);
    }
    vf_[gone].clear();
    alive_v_[gone] = 0;
    if (same) U_[keep] = 0.5 * (U_[a] + U_[b]);
    if (same && att_[keep]) {
      Vector3d n = SN_[a] + SN_[b];
      if (n.norm() > 0) SN_[keep] = n.normalized();
    }
    X_[keep] = p;
    ++st_.collapses;
    ++ops_;
    push_short_around(keep);
  }

  // §2.4.2, Fig 2.11a: cut along the 3-cycle a–b–e (which is no face), give
  // the smaller side copies a', b', e', cap both sides with a triangle.
  bool cut_neck(int a, int b, int e, int f1, int f2) {
    auto is_cut = [&](int u, int v) {
      auto in = [&](int x) { return x == a || x == b || x == e; };
      return in(u) && in(v) && u != v;
    };
    // Flood both sides at once; the side that runs out first is the smaller
    // one (cost ~ its size). Meeting means the cycle does not separate.
    std::vector<int> side(F_.size(), 0);  // 1: side of f1, 2: side of f2
    std::deque<int> q1{f1}, q2{f2};
    side[f1] = 1;
    side[f2] = 2;
    std::vector<int> s1{f1}, s2{f2}, ef;
    auto grow = [&](std::deque<int> &q, std::vector<int> &s, int mine) -> int {
      // one face expanded; returns -1 if the sides met, 1 if q is exhausted, 0 otherwise
      if (q.empty()) return 1;
      const int f = q.front();
      q.pop_front();
      for (int k = 0; k < 3; ++k) {
        const int u = F_[f][k], v = F_[f][(k + 1) % 3];
        if (is_cut(u, v)) continue;
        edge_faces(u, v, ef);
        for (int g : ef) {
          if (g == f) continue;
          if (side[g] == mine) continue;
          if (side[g] != 0) return -1;
          side[g] = mine;
          q.push_back(g);
          s.push_back(g);
        }
      }
      return q.empty() ? 1 : 0;
    };
    std::vector<int> *small = nullptr;
    int small_face = -1, big_face = -1;
    while (!small) {
      const int r1 = grow(q1, s1, 1);
      if (r1 < 0) return false;
      if (r1 == 1) {
        small = &s1;
        small_face = f1;
        big_face = f2;
        break;
      }
      const int r2 = grow(q2, s2, 2);
      if (r2 < 0) return false;
      if (r2 == 1) {
        small = &s2;
        small_face = f2;
        big_face = f1;
      }
    }
    // The small side must not also reach the other face of a-b (checked by the
    // flood) and must really be bounded by the cycle: every cut edge used once.
    const std::vector<int> small_faces = *small;
    // Orientation of the caps: each side's face at edge a-b has a->b or b->a;
    // its cap runs the opposite way.
    auto has_ab = [&](int f) {
      for (int k = 0; k < 3; ++k)
        if (F_[f][k] == a && F_[f][(k + 1) % 3] == b) return true;
      return false;
    };
    const bool big_ab = has_ab(big_face), small_ab = has_ab(small_face);
    if (big_ab == small_ab) return false;  // inconsistent orientation: leave it
    const int a2 = new_vertex_copy(a), b2 = new_vertex_copy(b), e2 = new_vertex_copy(e);
    for (int f : small_faces) {
      for (int k = 0; k < 3; ++k) {
        int &v = F_[f][k];
        int nv = v == a ? a2 : v == b ? b2 : v == e ? e2 : -1;
        if (nv < 0) continue;
        remove_face(vf_[v], f);
        v = nv;
        vf_[nv].push_back(f);
      }
    }
    if (big_ab) new_face(b, a, e);
    else new_face(a, b, e);
    if (small_ab) new_face(b2, a2, e2);
    else new_face(a2, b2, e2);
    ++st_.pinch_offs;
    // a-b and a'-b' are as short as before: the collapse continues on both sides.
    for (auto [u, v] : {std::pair<int, int>{a, b}, {a2, b2}}) {
      const double l = wlen(u, v);
      if (l < p_.l_min) minheap_.push({l, std::min(u, v), std::max(u, v)});
    }
    return true;
  }

  // ---------------------------------------------------------------- split
  void split_long_edges() {
    std::priority_queue<HeapEdge, std::vector<HeapEdge>, MaxOrder> heap;
    for (size_t f = 0; f < F_.size(); ++f) {
      if (!alive_f_[f]) continue;
      for (int k = 0; k < 3; ++k) {
        const int a = F_[f][k], b = F_[f][(k + 1) % 3];
        if (a > b) continue;
        const double l = wlen(a, b);
        if (l > p_.l_max) heap.push({l, a, b});
      }
    }
    std::vector<int> ef, nb;
    while (!heap.empty() && ops_ < p_.max_operations) {
      if (st_.splits >= split_cap_) {
        st_.capped = true;
        break;
      }
      const HeapEdge e = heap.top();
      heap.pop();
      const int a = e.a, b = e.b;
      if (!alive_v_[a] || !alive_v_[b]) continue;
      edge_faces(a, b, ef);
      if (ef.size() != 2) continue;
      const double l = wlen(a, b);
      if (l <= p_.l_max) continue;
      if (std::abs(l - e.key) > 1e-12 * (1 + l)) {
        heap.push({l, a, b});
        continue;
      }
      // Orient: f1 holds a->b, f2 holds b->a.
      int f1 = ef[0], f2 = ef[1];
      auto rot = [&](int f, int u, int v) {  // rotate F_[f] to (u, v, w)
        auto &t = F_[f];
        for (int k = 0; k < 3; ++k)
          if (t[k] == u && t[(k + 1) % 3] == v) {
            t = {u, v, t[(k + 2) % 3]};
            return true;
          }
        return false;
      };
      if (!rot(f1, a, b)) std::swap(f1, f2);
      if (!rot(f1, a, b) || !rot(f2, b, a)) continue;  // orientation broken: leave it
      const int c = F_[f1][2], d = F_[f2][2];
      const int m = new_vertex_copy(a);
      X_[m] = 0.5 * (X_[a] + X_[b]);
      U_[m] = 0.5 * (U_[a] + U_[b]);
      SV_[m] = 0.5 * (SV_[a] + SV_[b]);
      att_[m] = att_[a] && att_[b];
      contact_[m] = contact_[a] && contact_[b];
      Vector3d sn = SN_[a] + SN_[b];
      SN_[m] = sn.norm() > 0 ? Vector3d(sn.normalized()) : SN_[a];
      // (a,b,c) -> (a,m,c) + (m,b,c); (b,a,d) -> (b,m,d) + (m,a,d)
      F_[f1] = {a, m, c};
      F_[f2] = {b, m, d};
      remove_face(vf_[b], f1);
      remove_face(vf_[a], f2);
      vf_[m].push_back(f1);
      vf_[m].push_back(f2);
      new_face(m, b, c);
      new_face(m, a, d);
      ++st_.splits;
      ++ops_;
      neighbours(m, nb);
      for (int u : nb) {
        const double lu = wlen(m, u);
        if (lu > p_.l_max) heap.push({lu, std::min(m, u), std::max(m, u)});
      }
    }
  }

  // ---------------------------------------------------------------- flip
  static double cot_at(const Vector3d &o, const Vector3d &p, const Vector3d &q) {
    const Vector3d u = p - o, w = q - o;
    const double s = u.cross(w).norm();
    return s > 0 ? u.dot(w) / s : 1e30;
  }

  void flip_non_delaunay() {
    std::deque<std::pair<int, int>> queue;
    for (size_t f = 0; f < F_.size(); ++f) {
      if (!alive_f_[f]) continue;
      for (int k = 0; k < 3; ++k) {
        const int a = F_[f][k], b = F_[f][(k + 1) % 3];
        if (a < b) queue.emplace_back(a, b);
      }
    }
    std::vector<int> ef, na, nb, nc;
    size_t budget = 4 * queue.size() + 16;
    while (!queue.empty() && budget-- > 0 && ops_ < p_.max_operations) {
      auto [a, b] = queue.front();
      queue.pop_front();
      if (!alive_v_[a] || !alive_v_[b]) continue;
      // the contact line is never flipped (it would be cut, §2.4.1)
      if (contact_[a] && contact_[b]) continue;
      edge_faces(a, b, ef);
      if (ef.size() != 2) continue;
      int f1 = ef[0], f2 = ef[1];
      auto find_dir = [&](int f, int u, int v) {
        const auto &t = F_[f];
        for (int k = 0; k < 3; ++k)
          if (t[k] == u && t[(k + 1) % 3] == v) return true;
        return false;
      };
      if (!find_dir(f1, a, b)) std::swap(f1, f2);
      if (!find_dir(f1, a, b) || !find_dir(f2, b, a)) continue;
      const int c = third(F_[f1], a, b), d = third(F_[f2], a, b);
      if (c == d) continue;
      // A new edge between two attached vertices across a liquid face would
      // join the contact line through the liquid: not allowed.
      if (att_[c] && att_[d] && !(att_[a] && att_[b])) continue;
      if (!(cot_at(X_[c], X_[a], X_[b]) + cot_at(X_[d], X_[a], X_[b]) < -1e-9)) continue;
      neighbours(a, na);
      neighbours(b, nb);
      if (na.size() <= 3 || nb.size() <= 3) continue;
      neighbours(c, nc);
      if (std::find(nc.begin(), nc.end(), d) != nc.end()) continue;  // c-d exists already
      const Vector3d n1 = normal(F_[f1]), n2 = normal(F_[f2]);
      // Only nearly flat pairs: flipping across a ridge changes the shape.
      if (!(n1.dot(n2) > 0.5 * n1.norm() * n2.norm())) continue;
      const std::array<int, 3> t1{a, d, c}, t2{d, b, c};
      const Vector3d m1 = normal(t1), m2 = normal(t2), nn = n1 + n2;
      if (!(m1.dot(nn) > 0 && m2.dot(nn) > 0)) continue;
      // (a,b,c),(b,a,d) -> (a,d,c),(d,b,c)
      remove_face(vf_[b], f1);
      remove_face(vf_[a], f2);
      F_[f1] = t1;
      F_[f2] = t2;
      vf_[d].push_back(f1);
      vf_[c].push_back(f2);
      ++st_.flips;
      ++ops_;
      queue.emplace_back(std::min(a, d), std::max(a, d));
      queue.emplace_back(std::min(a, c), std::max(a, c));
      queue.emplace_back(std::min(b, d), std::max(b, d));
      queue.emplace_back(std::min(b, c), std::max(b, c));
    }
  }

  // ---------------------------------------------------------------- fragments
  // Fig 2.11b generalised: a pinch-off of a thin thread can cut off a piece
  // smaller than the mesh can represent (a few faces around one point, often
  // of zero or negative volume) that is not yet a tetrahedron and whose edges
  // can no longer be collapsed (valence 3). A component whose volume is below
  // that of a sphere of diameter 2 l_min — two shortest edges across, about
  // what a tetrahedron of edges l_min is — is deleted like the tetrahedron;
  // its volume is counted in volume_removed and its parent's rest volume goes
  // to the other parts.
  void remove_fragments() {
    const int n = int(X_.size());
    std::vector<int> parent(n);
    for (int i = 0; i < n; ++i) parent[i] = i;
    auto find = [&](int a) {
      while (parent[a] != a) a = parent[a] = parent[parent[a]];
      return a;
    };
    for (size_t f = 0; f < F_.size(); ++f) {
      if (!alive_f_[f]) continue;
      const int r0 = find(F_[f][0]);
      for (int k = 1; k < 3; ++k) {
        const int r = find(F_[f][k]);
        if (r != r0) parent[r] = r0;
      }
    }
    std::unordered_map<int, double> vol;
    for (size_t f = 0; f < F_.size(); ++f) {
      if (!alive_f_[f]) continue;
      const auto &t = F_[f];
      vol[find(t[0])] += X_[t[0]].dot(X_[t[1]].cross(X_[t[2]])) / 6.0;
    }
    const double v_min = M_PI / 6.0 * 8.0 * p_.l_min * p_.l_min * p_.l_min;
    std::vector<char> gone(n, 0);  // by component root
    for (const auto &[root, v] : vol) {
      if (v >= v_min) continue;
      st_.volume_removed += std::abs(v);
      ++st_.fragments_removed;
      gone[root] = 1;
    }
    if (st_.fragments_removed == 0) return;
    for (size_t f = 0; f < F_.size(); ++f) {
      if (!alive_f_[f] || !gone[find(F_[f][0])]) continue;
      alive_f_[f] = 0;
      for (int k = 0; k < 3; ++k) alive_v_[F_[f][k]] = 0;
    }
  }

  // ---------------------------------------------------------------- compact
  void compact() {
    const int n = int(X_.size());
    std::vector<char> used(n, 0);
    int nf = 0;
    for (size_t f = 0; f < F_.size(); ++f)
      if (alive_f_[f]) {
        ++nf;
        for (int k = 0; k < 3; ++k) used[F_[f][k]] = 1;
      }
    std::vector<int> idx(n, -1);
    int nv = 0;
    for (int i = 0; i < n; ++i)
      if (used[i] && alive_v_[i]) idx[i] = nv++;
    DropMesh &m = mesh_;
    const std::vector<double> old_rest = m.rest_volume;
    m.V.resize(nv, 3);
    m.vel.resize(nv, 3);
    m.solid_normal.resize(nv, 3);
    m.solid_velocity.resize(nv, 3);
    m.attached.assign(nv, 0);
    std::vector<int> origin(nv, -1);
    for (int i = 0; i < n; ++i) {
      const int j = idx[i];
      if (j < 0) continue;
      m.V.row(j) = X_[i];
      m.vel.row(j) = U_[i];
      m.solid_normal.row(j) = SN_[i];
      m.solid_velocity.row(j) = SV_[i];
      m.attached[j] = att_[i];
      origin[j] = origin_[i];
    }
    m.F.resize(nf, 3);
    int r = 0;
    for (size_t f = 0; f < F_.size(); ++f)
      if (alive_f_[f]) {
        for (int k = 0; k < 3; ++k) m.F(r, k) = idx[F_[f][k]];
        ++r;
      }
    m.update_components();
    // Rest volumes: a drop that split shares its own among its parts in
    // proportion to their current volumes (§2.4.2: the loss is spread over
    // the parts and restored by the global correction).
    std::vector<int> parent;
    inherit_rest_volumes(m, origin, old_rest, parent);
    st_.drops_after = m.n_drops;
  }
};

}  // namespace

RemeshStats remesh(DropMesh &mesh, const RemeshParams &p) {
  Remesher r(mesh, p);
  return r.run();
}

}  // namespace drops
