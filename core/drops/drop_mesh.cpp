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
  build_mesh_topology(n_vertices(), F, *t);
  topo_ = t;
  return *topo_;
}

void cotan_laplacian_values(const DropMesh &mesh, std::vector<double> &val, Eigen::VectorXd *areas) {
  geometry::cotangent_laplacian_values(mesh.V, mesh.F, mesh.topology(), geometry::kCotClamp, val, areas);
}

SpMat cotan_laplacian(const DropMesh &mesh) {
  std::vector<double> val;
  cotan_laplacian_values(mesh, val);
  return geometry::cotangent_laplacian_matrix(mesh.topology(), val);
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

}  // namespace drops
