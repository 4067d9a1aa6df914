// The drop mesh of the real-time water-drop method (thesis ch. 2, §2.2).
//
// Every drop is a closed, consistently oriented triangle mesh (outward normals,
// counter-clockwise seen from outside); all drops of a scene live in one mesh
// and a drop is one connected component. The operators of §2.3 (external
// forces, mean-curvature flow, contact angle, volume correction) each update
// the vertex velocities and positions in place, in that order (Fig 2.2); the
// output of one is the input of the next.
//
// Units: positions mm, velocities mm/s, volumes mm³, time s.
//
// The geometry helpers below (areas, normals, cotangent Laplacian, volumes)
// are shared by all operator files.
#pragma once
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <Eigen/Sparse>
#include <memory>
#include <vector>

namespace drops {

using RowMatX3d = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;
using RowMatX3i = Eigen::Matrix<int, Eigen::Dynamic, 3, Eigen::RowMajor>;
using SpMat = Eigen::SparseMatrix<double>;

// One-ring adjacency in CSR form: neighbours of i are nbr[off[i] .. off[i+1]).
struct OneRing {
  std::vector<int> off, nbr;
};

// Everything the per-step operators derive from the faces alone, built once
// per topology (DropMesh::topology() rebuilds it only when F changed: the
// remeshing changes F once per step, five operators read it).
struct MeshTopology {
  RowMatX3i F;                    // the faces it was built from
  OneRing ring;                   // sorted neighbours of each vertex
  // Pattern of the cotangent Laplacian (eq 2.6-2.7) in CSR: row i holds its
  // sorted neighbours and i itself; diag[i] is the position of (i, i).
  std::vector<int> lap_off, lap_col, lap_diag;
  // slot(f, 2o), slot(f, 2o+1): positions of (i, j) in row i and of (j, i) in
  // row j for the edge (i, j) opposite corner o of face f.
  Eigen::Matrix<int, Eigen::Dynamic, 6, Eigen::RowMajor> slot;
  RowMatX3i face_nbr;             // face across edge (F(f,k), F(f,k+1)), -1 unless exactly two faces
  std::vector<int> vf_off, vf_corner;  // faces around each vertex, as 3 f + corner
};

struct DropMesh {
  RowMatX3d V;    // (n,3) vertex positions [mm]
  RowMatX3d vel;  // (n,3) vertex velocities [mm/s]
  RowMatX3i F;    // (m,3) vertex indices, outward orientation

  // Set by the external-force operator (§2.3.1): the vertex touched a solid
  // in this step. Attached vertices carry a position constraint in the later
  // operators (they stay on the solid, §2.2 last paragraph).
  std::vector<char> attached;  // (n)
  RowMatX3d solid_normal;      // (n,3) unit outward solid normal at attached vertices
  RowMatX3d solid_velocity;    // (n,3) solid velocity v_s at attached vertices [mm/s]

  // Drops = connected components.
  std::vector<int> drop_of_vertex;  // (n)
  int n_drops = 0;
  std::vector<double> rest_volume;  // (n_drops) recorded volume each drop must keep [mm³]
  // Rigid velocity of each drop (translation, rotation about the area centroid),
  // recorded explicitly by the volume correction (§2.3.4).
  RowMatX3d rigid_linear, rigid_angular;  // (n_drops,3) [mm/s], [rad/s]

  // Copies V and F, zero velocities, nothing attached, rest volumes = current.
  // Throws std::invalid_argument on an index out of range or a non-finite position.
  DropMesh(const Eigen::Ref<const RowMatX3d> &V, const Eigen::Ref<const RowMatX3i> &F);

  int n_vertices() const { return int(V.rows()); }
  int n_faces() const { return int(F.rows()); }

  // Recomputes drop_of_vertex/n_drops from F (after topology changes).
  void update_components();

  // Adjacency of the current F, cached until F changes (compared by content,
  // so any code that edits F stays correct).
  const MeshTopology &topology() const;

 private:
  mutable std::shared_ptr<const MeshTopology> topo_;
};

// ---- geometry helpers (all take positions and faces, no state) ----

// (m,3) face normals scaled by twice the face area (cross product of two edges).
RowMatX3d face_normals_x2(const RowMatX3d &V, const RowMatX3i &F);

// (n,3) unit vertex normals, area-weighted average of the incident face normals.
RowMatX3d vertex_normals(const RowMatX3d &V, const RowMatX3i &F);

// (n) mixed Voronoi areas (Meyer, Desbrun, Schröder & Barr 2003; the thesis'
// ref [141]). They sum to the total area and are the lumped mass matrix M.
Eigen::VectorXd mixed_areas(const RowMatX3d &V, const RowMatX3i &F);

// (n,n) cotangent Laplacian L of eq 2.6-2.7: l_ij = -(cot a_ij + cot b_ij)/2,
// l_ii = -sum_j l_ij. Symmetric positive semi-definite; M^-1 L X = -Δ_S X.
// Cotangents are clamped to ±kCotClamp so a sliver triangle cannot blow up
// the system (the remesher removes slivers; this only bounds a bad step).
constexpr double kCotClamp = 1e3;
SpMat cotan_laplacian(const RowMatX3d &V, const RowMatX3i &F);

// The same L as values on the cached pattern (MeshTopology::lap_*), no
// allocation of a sparse matrix; and Y = L X for (n,3) X.
// areas (optional): the mixed Voronoi areas of mixed_areas(), from the same face loop.
void cotan_laplacian_values(const DropMesh &mesh, std::vector<double> &val, Eigen::VectorXd *areas = nullptr);
void laplacian_multiply(const MeshTopology &t, const std::vector<double> &val, const RowMatX3d &X, RowMatX3d &Y);

// Enclosed volume of each drop [mm³] (divergence theorem; exact for closed meshes).
std::vector<double> drop_volumes(const DropMesh &mesh);

// Rest volumes after a topology change (remeshing, resampling) that rebuilt F and
// called update_components(): origin[j] is the drop vertex j belonged to before
// (-1: none), old_rest the rest volumes then. A new drop's parent is its vertices'
// old drop; a parent's rest volume is shared among its parts in proportion to
// their volumes (equally when all of them are empty: the global correction
// restores the rest); a drop without a parent takes its own volume. Returns the
// new drops' volumes and sets parent[d] (-1: none).
std::vector<double> inherit_rest_volumes(DropMesh &mesh, const std::vector<int> &origin,
                                         const std::vector<double> &old_rest, std::vector<int> &parent);

OneRing one_ring(int n_vertices, const RowMatX3i &F);

// Faces around each vertex in CSR form: faces of i are face[off[i] .. off[i+1]).
// Built by counting (O(faces), no per-vertex allocation): the per-step
// operators use it instead of sorting edges.
struct VertexFaces {
  std::vector<int> off, face;
};
VertexFaces vertex_faces(int n_vertices, const RowMatX3i &F);

// The face across each edge: nbr(f,k) is the other face of edge
// (F(f,k), F(f,k+1)), -1 when that edge does not have exactly two faces.
RowMatX3i face_neighbours(int n_vertices, const RowMatX3i &F);

}  // namespace drops
