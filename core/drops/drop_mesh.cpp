// Drop mesh state and the shared geometry helpers (drop_mesh.h).
#include "drops/drop_mesh.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <stdexcept>
#include <string>

namespace drops {

using Eigen::Vector3d;

DropMesh::DropMesh(const Eigen::Ref<const RowMatX3d> &V_, const Eigen::Ref<const RowMatX3i> &F_)
    : V(V_), F(F_) {
  const int n = int(V.rows());
  if (!V.allFinite()) throw std::invalid_argument("V: non-finite vertex position");
  for (int f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k)
      if (F(f, k) < 0 || F(f, k) >= n)
        throw std::invalid_argument("F: vertex index " + std::to_string(F(f, k)) + " out of range in face " +
                                    std::to_string(f));
  vel = RowMatX3d::Zero(n, 3);
  attached.assign(n, 0);
  solid_normal = RowMatX3d::Zero(n, 3);
  solid_velocity = RowMatX3d::Zero(n, 3);
  update_components();
  rest_volume = drop_volumes(*this);
}

void DropMesh::update_components() {
  // Union-find over face edges: a drop is a connected component.
  const int n = int(V.rows());
  std::vector<int> parent(n);
  std::iota(parent.begin(), parent.end(), 0);
  auto find = [&](int a) {
    while (parent[a] != a) a = parent[a] = parent[parent[a]];
    return a;
  };
  for (int f = 0; f < F.rows(); ++f)
    for (int k = 1; k < 3; ++k) {
      int a = find(F(f, 0)), b = find(F(f, k));
      if (a != b) parent[b] = a;
    }
  // Only vertices used by faces form drops; unused vertices get -1.
  std::vector<char> used(n, 0);
  for (int f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k) used[F(f, k)] = 1;
  std::vector<int> label(n, -1);
  drop_of_vertex.assign(n, -1);
  n_drops = 0;
  for (int i = 0; i < n; ++i) {
    if (!used[i]) continue;
    int r = find(i);
    if (label[r] < 0) label[r] = n_drops++;
    drop_of_vertex[i] = label[r];
  }
  rigid_linear = RowMatX3d::Zero(n_drops, 3);
  rigid_angular = RowMatX3d::Zero(n_drops, 3);
}

const MeshTopology &DropMesh::topology() const {
  if (topo_ && topo_->F.rows() == F.rows() &&
      std::equal(F.data(), F.data() + F.size(), topo_->F.data()))
    return *topo_;
  // Rebuilt in place when nobody else holds the old one: its buffers are
  // reused (at 50k faces fresh ones cost more in page faults than the build).
  std::shared_ptr<MeshTopology> t;
  if (topo_ && topo_.use_count() == 1) t = std::const_pointer_cast<MeshTopology>(topo_);
  else t = std::make_shared<MeshTopology>();
  const int n = n_vertices(), m = n_faces();
  t->F = F;
  // faces around each vertex (counting sort), as (face, corner)
  std::vector<int> &vo = t->vf_off, &vc = t->vf_corner;
  vo.assign(n + 1, 0);
  for (int f = 0; f < m; ++f)
    for (int k = 0; k < 3; ++k) ++vo[F(f, k) + 1];
  for (int i = 0; i < n; ++i) vo[i + 1] += vo[i];
  vc.resize(vo[n]);
  {
    std::vector<int> fill(vo.begin(), vo.end() - 1);
    for (int f = 0; f < m; ++f)
      for (int k = 0; k < 3; ++k) vc[fill[F(f, k)]++] = 3 * f + k;
  }
  // One pass per vertex i over its half-edges: each incident face (f, corner k)
  // gives the neighbour next to i (half-edge i -> j in f) and the one before
  // it (j -> i in f). Sorted by neighbour, they give the one-ring, the
  // Laplacian row with its diagonal, every face's slots into that row, and
  // the face across each edge (one face with i -> j and one with j -> i).
  struct Item {
    int j;     // neighbour
    int f, k;  // face and the corner of i in it
    bool next; // j follows i in f (i -> j), else precedes it (j -> i)
  };
  std::vector<Item> items;
  OneRing &r = t->ring;
  r.off.assign(n + 1, 0);
  r.nbr.clear();
  r.nbr.reserve(vc.size());
  t->lap_off.assign(n + 1, 0);
  t->lap_col.clear();
  t->lap_col.reserve(vc.size() + n);
  t->lap_diag.assign(n, 0);
  t->slot.resize(m, 6);
  t->face_nbr.setConstant(m, 3, -1);
  for (int i = 0; i < n; ++i) {
    items.clear();
    for (int q = vo[i]; q < vo[i + 1]; ++q) {
      const int f = vc[q] / 3, k = vc[q] % 3;
      items.push_back({F(f, (k + 1) % 3), f, k, true});
      items.push_back({F(f, (k + 2) % 3), f, k, false});
    }
    std::sort(items.begin(), items.end(), [](const Item &a, const Item &b) { return a.j < b.j; });
    t->lap_off[i] = int(t->lap_col.size());
    bool diag = false;
    for (size_t a = 0; a < items.size();) {
      size_t b = a;
      while (b < items.size() && items[b].j == items[a].j) ++b;
      const int j = items[a].j;
      if (!diag && j > i) {
        t->lap_diag[i] = int(t->lap_col.size());
        t->lap_col.push_back(i);
        diag = true;
      }
      const int pos = int(t->lap_col.size());
      t->lap_col.push_back(j);
      r.nbr.push_back(j);
      int n_next = 0, n_prev = 0, f_next = -1, k_next = -1, f_prev = -1;
      for (size_t c = a; c < b; ++c) {
        const Item &it = items[c];
        // half-edge i -> j is the edge opposite corner k+2 of f (its (i, j) slot);
        // j -> i is the edge opposite corner k+1 (its (i, j) slot is the second)
        if (it.next) {
          t->slot(it.f, 2 * ((it.k + 2) % 3)) = pos;
          ++n_next;
          f_next = it.f;
          k_next = it.k;
        } else {
          t->slot(it.f, 2 * ((it.k + 1) % 3) + 1) = pos;
          ++n_prev;
          f_prev = it.f;
        }
      }
      if (n_next == 1 && n_prev == 1) t->face_nbr(f_next, k_next) = f_prev;
      a = b;
    }
    if (!diag) {
      t->lap_diag[i] = int(t->lap_col.size());
      t->lap_col.push_back(i);
    }
    r.off[i + 1] = int(r.nbr.size());
  }
  t->lap_off[n] = int(t->lap_col.size());
  topo_ = t;
  return *topo_;
}

void cotan_laplacian_values(const DropMesh &mesh, std::vector<double> &val, Eigen::VectorXd *areas) {
  const MeshTopology &t = mesh.topology();
  val.assign(t.lap_col.size(), 0.0);
  if (areas) areas->setZero(mesh.n_vertices());
  const RowMatX3d &V = mesh.V;
  const RowMatX3i &F = mesh.F;
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    const int id[3] = {F(f, 0), F(f, 1), F(f, 2)};
    const Vector3d p[3] = {V.row(id[0]), V.row(id[1]), V.row(id[2])};
    double cot[3], e2[3], s = 0;
    for (int o = 0; o < 3; ++o) {  // corner o is opposite edge (i, j)
      const Vector3d u = p[(o + 1) % 3] - p[o], w = p[(o + 2) % 3] - p[o];
      s = u.cross(w).norm();  // twice the face area, the same from every corner
      cot[o] = s > 0 ? u.dot(w) / s : kCotClamp;
      e2[o] = (u - w).squaredNorm();
    }
    for (int o = 0; o < 3; ++o) {
      const int i = id[(o + 1) % 3], j = id[(o + 2) % 3];
      const double h = 0.5 * std::clamp(cot[o], -kCotClamp, kCotClamp);
      val[t.slot(f, 2 * o)] -= h;
      val[t.slot(f, 2 * o + 1)] -= h;
      val[t.lap_diag[i]] += h;
      val[t.lap_diag[j]] += h;
    }
    if (!areas || !(s > 0)) continue;
    // mixed Voronoi areas, as mixed_areas(): Voronoi part unless a corner is obtuse
    int obtuse = -1;
    for (int o = 0; o < 3; ++o)
      if (cot[o] < 0) obtuse = o;
    if (obtuse < 0) {
      for (int o = 0; o < 3; ++o) {
        const double a = e2[o] * cot[o] / 8.0;
        (*areas)[id[(o + 1) % 3]] += a;
        (*areas)[id[(o + 2) % 3]] += a;
      }
    } else {
      const double area = 0.5 * s;
      for (int o = 0; o < 3; ++o) (*areas)[id[o]] += (o == obtuse ? 0.5 : 0.25) * area;
    }
  }
}

void laplacian_multiply(const MeshTopology &t, const std::vector<double> &val, const RowMatX3d &X, RowMatX3d &Y) {
  const int n = int(t.lap_diag.size());
  Y.resize(n, 3);
  for (int i = 0; i < n; ++i) {
    double y0 = 0, y1 = 0, y2 = 0;
    for (int q = t.lap_off[i]; q < t.lap_off[i + 1]; ++q) {
      const double v = val[q];
      const int j = t.lap_col[q];
      y0 += v * X(j, 0);
      y1 += v * X(j, 1);
      y2 += v * X(j, 2);
    }
    Y(i, 0) = y0;
    Y(i, 1) = y1;
    Y(i, 2) = y2;
  }
}

RowMatX3d face_normals_x2(const RowMatX3d &V, const RowMatX3i &F) {
  RowMatX3d N(F.rows(), 3);
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    Vector3d a = V.row(F(f, 0)), b = V.row(F(f, 1)), c = V.row(F(f, 2));
    N.row(f) = (b - a).cross(c - a);
  }
  return N;
}

RowMatX3d vertex_normals(const RowMatX3d &V, const RowMatX3i &F) {
  const RowMatX3d FN = face_normals_x2(V, F);
  RowMatX3d N = RowMatX3d::Zero(V.rows(), 3);
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k) N.row(F(f, k)) += FN.row(f);
  for (Eigen::Index i = 0; i < N.rows(); ++i) {
    double l = N.row(i).norm();
    if (l > 0) N.row(i) /= l;
  }
  return N;
}

Eigen::VectorXd mixed_areas(const RowMatX3d &V, const RowMatX3i &F) {
  Eigen::VectorXd A = Eigen::VectorXd::Zero(V.rows());
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    const int i[3] = {F(f, 0), F(f, 1), F(f, 2)};
    Vector3d p[3] = {V.row(i[0]), V.row(i[1]), V.row(i[2])};
    const double area = 0.5 * (p[1] - p[0]).cross(p[2] - p[0]).norm();
    if (!(area > 0)) continue;
    // Angle at corner k is obtuse iff the dot product of its two edges is negative.
    int obtuse = -1;
    for (int k = 0; k < 3; ++k)
      if ((p[(k + 1) % 3] - p[k]).dot(p[(k + 2) % 3] - p[k]) < 0) obtuse = k;
    if (obtuse < 0) {
      // Voronoi region: corner k gets (|e_kj|² cot(angle opposite e_kj)) / 8 over its two edges.
      for (int k = 0; k < 3; ++k) {
        const int j = (k + 1) % 3, o = (k + 2) % 3;  // edge k-j, opposite corner o
        Vector3d u = p[k] - p[o], w = p[j] - p[o];
        const double cot = u.dot(w) / u.cross(w).norm();
        const double e2 = (p[j] - p[k]).squaredNorm();
        A[i[k]] += e2 * cot / 8.0;
        A[i[j]] += e2 * cot / 8.0;
      }
    } else {
      for (int k = 0; k < 3; ++k) A[i[k]] += (k == obtuse ? 0.5 : 0.25) * area;
    }
  }
  return A;
}

SpMat cotan_laplacian(const RowMatX3d &V, const RowMatX3i &F) {
  // Assembled straight into compressed storage on the one-ring pattern (plus
  // the diagonal): no triplet sort, which was most of the cost at 20k faces.
  const int n = int(V.rows());
  const OneRing ring = one_ring(n, F);
  SpMat L(n, n);
  L.resizeNonZeros(ring.off[n] + n);
  int *outer = L.outerIndexPtr(), *inner = L.innerIndexPtr();
  double *val = L.valuePtr();
  int p = 0;
  for (int j = 0; j < n; ++j) {  // column j: its neighbours and j itself, sorted
    outer[j] = p;
    bool diag = false;
    for (int q = ring.off[j]; q < ring.off[j + 1]; ++q) {
      const int i = ring.nbr[q];
      if (!diag && i > j) {
        inner[p++] = j;
        diag = true;
      }
      inner[p++] = i;
    }
    if (!diag) inner[p++] = j;
  }
  outer[n] = p;
  std::fill(val, val + p, 0.0);
  auto at = [&](int i, int j) -> double & {
    for (int q = outer[j]; q < outer[j + 1]; ++q)
      if (inner[q] == i) return val[q];
    return val[outer[j]];  // unreachable: (i, j) is on the one-ring pattern
  };
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    for (int o = 0; o < 3; ++o) {  // corner o is opposite edge (i, j)
      const int i = F(f, (o + 1) % 3), j = F(f, (o + 2) % 3), c = F(f, o);
      Vector3d u = V.row(i) - V.row(c), w = V.row(j) - V.row(c);
      const double s = u.cross(w).norm();
      double cot = s > 0 ? u.dot(w) / s : kCotClamp;
      cot = std::clamp(cot, -kCotClamp, kCotClamp);
      const double h = 0.5 * cot;  // -l_ij contribution of this face
      at(i, j) -= h;
      at(j, i) -= h;
      at(i, i) += h;
      at(j, j) += h;
    }
  }
  return L;
}

std::vector<double> inherit_rest_volumes(DropMesh &m, const std::vector<int> &origin,
                                         const std::vector<double> &old_rest, std::vector<int> &parent) {
  const std::vector<double> vol = drop_volumes(m);
  const int k = int(old_rest.size());
  parent.assign(m.n_drops, -1);
  for (int j = 0; j < m.n_vertices(); ++j)
    if (m.drop_of_vertex[j] >= 0 && origin[j] >= 0) parent[m.drop_of_vertex[j]] = origin[j];
  std::vector<double> parent_vol(k, 0.0);
  std::vector<int> parent_parts(k, 0);
  for (int d = 0; d < m.n_drops; ++d)
    if (parent[d] >= 0 && parent[d] < k) {
      parent_vol[parent[d]] += std::max(vol[d], 0.0);
      parent_parts[parent[d]] += 1;
    }
  m.rest_volume.assign(m.n_drops, 0.0);
  for (int d = 0; d < m.n_drops; ++d) {
    const int q = parent[d];
    if (q < 0 || q >= k) {
      m.rest_volume[d] = std::max(vol[d], 0.0);
      continue;
    }
    m.rest_volume[d] = parent_vol[q] > 0 ? old_rest[q] * std::max(vol[d], 0.0) / parent_vol[q]
                                         : old_rest[q] / parent_parts[q];
  }
  return vol;
}

std::vector<double> drop_volumes(const DropMesh &mesh) {
  std::vector<double> vol(mesh.n_drops, 0.0);
  for (Eigen::Index f = 0; f < mesh.F.rows(); ++f) {
    Vector3d a = mesh.V.row(mesh.F(f, 0)), b = mesh.V.row(mesh.F(f, 1)), c = mesh.V.row(mesh.F(f, 2));
    // Signed tetrahedron volume with the drop's first vertex as apex would be
    // more accurate far from the origin; the origin is fine at mm scale.
    vol[mesh.drop_of_vertex[mesh.F(f, 0)]] += a.dot(b.cross(c)) / 6.0;
  }
  return vol;
}

VertexFaces vertex_faces(int n, const RowMatX3i &F) {
  VertexFaces vf;
  vf.off.assign(n + 1, 0);
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k) ++vf.off[F(f, k) + 1];
  for (int i = 0; i < n; ++i) vf.off[i + 1] += vf.off[i];
  vf.face.resize(vf.off[n]);
  std::vector<int> fill(vf.off.begin(), vf.off.end() - 1);
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k) vf.face[fill[F(f, k)]++] = int(f);
  return vf;
}

RowMatX3i face_neighbours(int n, const RowMatX3i &F) {
  const VertexFaces vf = vertex_faces(n, F);
  RowMatX3i N = RowMatX3i::Constant(F.rows(), 3, -1);
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int a = F(f, k), b = F(f, (k + 1) % 3);
      int other = -1, count = 0;
      for (int q = vf.off[a]; q < vf.off[a + 1]; ++q) {
        const int g = vf.face[q];
        if (g == f) continue;
        if (F(g, 0) == b || F(g, 1) == b || F(g, 2) == b) {
          other = g;
          ++count;
        }
      }
      if (count == 1) N(f, k) = other;
    }
  return N;
}

OneRing one_ring(int n, const RowMatX3i &F) {
  // Neighbours from the faces around each vertex, deduplicated in place (valences
  // are ~6, so a linear scan beats sorting per-vertex vectors).
  const VertexFaces vf = vertex_faces(n, F);
  OneRing r;
  r.off.assign(n + 1, 0);
  r.nbr.reserve(vf.face.size());
  for (int i = 0; i < n; ++i) {
    const size_t start = r.nbr.size();
    for (int q = vf.off[i]; q < vf.off[i + 1]; ++q) {
      const int f = vf.face[q];
      for (int k = 0; k < 3; ++k) {
        const int j = F(f, k);
        if (j == i) continue;
        bool seen = false;
        for (size_t t = start; t < r.nbr.size(); ++t)
          if (r.nbr[t] == j) {
            seen = true;
            break;
          }
        if (!seen) r.nbr.push_back(j);
      }
    }
    std::sort(r.nbr.begin() + start, r.nbr.end());
    r.off[i + 1] = int(r.nbr.size());
  }
  return r;
}

}  // namespace drops
