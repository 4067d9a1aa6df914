// Adjacency of a triangle mesh, built once per topology: the faces around
// each vertex, the sorted one-ring, the face across each edge, and the CSR
// pattern of the vertex-vertex operators (the cotangent Laplacian of
// geometry/cotangent_laplacian.h) with every face's slots into it, so that
// per-step assembly is a scatter with no search and no allocation.
//
// Input: F (m,3) vertex indices of n vertices. Built by one pass per vertex
// over its half-edges (counting sort, no hashing): O(m log valence).
#pragma once
#include <vector>

#include "geometry/mesh_types.h"

namespace geometry {

// One-ring adjacency in CSR form: neighbours of i are nbr[off[i] .. off[i+1]).
struct OneRing {
  std::vector<int> off, nbr;
};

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

// Fills t from F (n vertices); t's buffers are reused when it held a mesh before.
void build_mesh_topology(int n_vertices, const RowMatX3i &F, MeshTopology &t);

}  // namespace geometry
