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
// The mesh geometry (adjacency, normals, areas, the cotangent Laplacian) is
// in core/geometry; the drop mesh caches its adjacency (topology()).
#pragma once
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <memory>
#include <vector>

#include "geometry/cotangent_laplacian.h"
#include "geometry/mesh_adjacency.h"
#include "geometry/surface_measures.h"

namespace drops {

using geometry::face_normals_x2;
using geometry::laplacian_multiply;
using geometry::MeshTopology;
using geometry::mixed_areas;
using geometry::OneRing;
using geometry::RowMatX3d;
using geometry::RowMatX3i;
using geometry::SpMat;
using geometry::vertex_normals;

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

// The cotangent Laplacian L of eq 2.6-2.7 (geometry/cotangent_laplacian.h)
// of the current positions on the cached pattern (mesh.topology()),
// cotangents clamped to ±kCotClamp; areas (optional): the mixed Voronoi
// areas (the lumped mass matrix M) from the same corner loop.
void cotan_laplacian_values(const DropMesh &mesh, std::vector<double> &val, Eigen::VectorXd *areas = nullptr);

// The same L as an (n,n) sparse matrix (for the tests).
SpMat cotan_laplacian(const DropMesh &mesh);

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

}  // namespace drops
