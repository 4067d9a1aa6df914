// AABB tree over a triangle mesh: exact closest point and signed distance.
//
// Used by the mold SDF (thermoforming §4.3.1.3), the pattern mapper (§4.3.3:
// closest point on the mold for each pixel) and the droplet solver (drops on
// solids). Pure Eigen, no Python: other core files include this header and
// call the queries from inside their own OpenMP loops (all queries are const
// and thread-safe).
//
// Inputs:  V (n,3) vertex positions [mm], F (m,3) vertex indices (0-based).
// Signed distance: negative inside. The sign comes from the angle-weighted
// pseudonormal of the closest feature (face, edge or vertex; Bærentzen &
// Aanæs 2005), which is exact for a CLOSED, CONSISTENTLY ORIENTED mesh with
// OUTWARD normals (counter-clockwise seen from outside). For open or
// inconsistently oriented meshes the sign is meaningless away from the surface;
// the unsigned distance is always exact.
#pragma once
#include <Eigen/Core>
#include <Eigen/Geometry>  // cross()
#include <limits>
#include <vector>

namespace geometry {

class MeshBVH {
public:
  using RowMatX3d = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;
  using RowMatX3i = Eigen::Matrix<int, Eigen::Dynamic, 3, Eigen::RowMajor>;

  // Which part of the triangle the closest point lies on. Decides which
  // pseudonormal gives the sign: only the normal of the closest *feature* is
  // guaranteed to see the point on the correct side.
  enum Feature : int { kFace = 0, kVertex0 = 1, kVertex1 = 2, kVertex2 = 3,
                       kEdge01 = 4, kEdge12 = 5, kEdge20 = 6 };

  struct Hit {
    double sqr_dist = std::numeric_limits<double>::infinity();
    int face = -1;                           // index into F, -1: none found
    Eigen::Vector3d bary{0, 0, 0};           // point = sum bary[i] * V(F(face,i))
    Eigen::Vector3d point{0, 0, 0};          // closest point on the mesh [mm]
    int feature = kFace;
  };

  // Copies V and F. Throws std::invalid_argument on an index out of range.
  MeshBVH(const Eigen::Ref<const RowMatX3d> &V, const Eigen::Ref<const RowMatX3i> &F);

  int n_vertices() const { return int(V_.rows()); }
  int n_faces() const { return int(F_.rows()); }
  const RowMatX3d &V() const { return V_; }
  const RowMatX3i &F() const { return F_; }

  // Exact closest point (Ericson, Real-Time Collision Detection §5.1.5).
  // Only faces strictly closer than sqrt(max_sqr_dist) are considered; if
  // none is, the Hit has face == -1. Ties are broken towards the smaller face
  // index, so the answer does not depend on traversal or thread count.
  // hint_face (optional): a face likely to be close (e.g. the previous
  // query's answer for coherent queries); it only seeds the search bound and
  // never changes the answer.
  Hit closest_point(const Eigen::Vector3d &p,
                    double max_sqr_dist = std::numeric_limits<double>::infinity(),
                    int hint_face = -1) const;

  // Signed distance [mm], negative inside (see header comment for validity).
  // hit (optional) receives the closest point; hint_face as in closest_point.
  double signed_distance(const Eigen::Vector3d &p, Hit *hit = nullptr, int hint_face = -1) const;

  // Angle-weighted pseudonormal (not normalised) of the hit's feature.
  Eigen::Vector3d pseudonormal(const Hit &hit) const;

  // Every face closer than `radius` [mm] to p, appended to `out` with its
  // exact closest point (a Hit each), in no particular order. (The web map:
  // all parts of the formed sheet near a point, filtered by the caller.)
  void faces_within(const Eigen::Vector3d &p, double radius, std::vector<Hit> &out) const;

  // First face the ray origin + t dir crosses for t in (t_min, t_max)
  // (Möller–Trumbore, both sides of a face; faces parallel to the ray are
  // not hit). Returns t [units of |dir|] and writes the face (-1: none, then
  // t = inf). skip_face (optional) is never hit: the face the ray starts on.
  // (The undercut map: is a mold point shadowed from above; mesh_ray_cast.cpp.)
  double first_ray_hit(const Eigen::Vector3d &origin, const Eigen::Vector3d &dir, double t_min, double t_max,
                       int &face, int skip_face = -1) const;

private:
  struct Node {
    Eigen::Vector3d lo, hi;
    int first;   // leaf: first slot in tris_; inner: index of the right child
    int count;   // leaf: number of triangles (>0); inner: 0 (left child = this+1)
  };
  // Triangles copied in leaf order so a leaf's corners are contiguous in memory.
  struct Tri {
    Eigen::Vector3d a, b, c;
    int face;
  };

  int build(std::vector<int> &order, std::vector<Eigen::Vector3d> &centroids, int begin, int end);

  RowMatX3d V_;
  RowMatX3i F_;
  std::vector<Node> nodes_;
  std::vector<Tri> tris_;
  RowMatX3d face_normal_;    // unit face normals (zero for degenerate faces)
  RowMatX3d vertex_normal_;  // sum over faces of angle * unit normal
  RowMatX3d edge_normal_;    // row 3f+k: edge (F(f,k), F(f,k+1)), sum of adjacent unit normals
};

// Many queries at once, on the OpenMP threads (each thread seeds its search
// with its previous answer; the answers do not depend on it).
// P (k,3) [mm] -> dist (k,) unsigned [mm], face (k,) (-1: none), bary (k,3),
// point (k,3) [mm]; a non-finite query gives dist = inf, face = -1.
void closest_points(const MeshBVH &bvh, const Eigen::Ref<const MeshBVH::RowMatX3d> &P, Eigen::VectorXd &dist,
                    Eigen::VectorXi &face, MeshBVH::RowMatX3d &bary, MeshBVH::RowMatX3d &point);
// P (k,3) [mm] -> signed distance (k,) [mm], negative inside; NaN for a
// non-finite query or an empty mesh.
Eigen::VectorXd signed_distances(const MeshBVH &bvh, const Eigen::Ref<const MeshBVH::RowMatX3d> &P);
// Rays O (k,3) [mm] + t D (k,3), t_min < t < t_max, on the OpenMP threads: the first
// hit's t (k,) (inf: none) and face (k,) (-1: none); mesh_ray_cast.cpp.
void first_ray_hits(const MeshBVH &bvh, const Eigen::Ref<const MeshBVH::RowMatX3d> &O,
                    const Eigen::Ref<const MeshBVH::RowMatX3d> &D, double t_min, double t_max, Eigen::VectorXd &t,
                    Eigen::VectorXi &face);

}  // namespace geometry
