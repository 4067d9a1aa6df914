// The cotangent Laplacian of a triangle mesh (thesis eq 2.6-2.7; the same
// matrix is the P1 finite-element stiffness of eq 3.2):
//
//     L_ij = -(cot α_ij + cot β_ij) / 2     for the edge ij, α_ij and β_ij the
//                                           angles opposite it in its triangles
//     L_ii = -Σ_j L_ij
//
// Symmetric positive semi-definite, dimensionless; with the mixed areas M,
// M^-1 L X = -Δ_S X (the discrete Laplace-Beltrami operator on positions X).
// This file holds the one implementation: the corner cotangents of a triangle
// and the share of L each triangle adds, assembled into a cached CSR pattern
// (drops, every step), a sparse matrix, or triplets (the 2D film mesh).
//
// Cotangent clamp: the drops bound every cotangent to ±kCotClamp (a sliver
// triangle the remesher has not removed yet must not blow up the system, and
// a degenerate corner counts as +kCotClamp); the film rejects degenerate
// triangles before assembly and passes kNoClamp.
#pragma once
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include <Eigen/Geometry>

#include "geometry/mesh_adjacency.h"
#include "geometry/mesh_types.h"

namespace geometry {

constexpr double kCotClamp = 1e3;
constexpr double kNoClamp = std::numeric_limits<double>::infinity();

inline double cross_norm(const Eigen::Vector3d &u, const Eigen::Vector3d &w) { return u.cross(w).norm(); }
inline double cross_norm(const Eigen::Vector2d &u, const Eigen::Vector2d &w) {
  return std::abs(u[0] * w[1] - u[1] * w[0]);
}

// Corner cotangents of the triangle p[0..2] (2D or 3D): cot[o] = u·w / |u×w|
// with u, w the edges leaving corner o (degenerate_cot where |u×w| = 0);
// e2[o] = |u - w|², the squared length of the edge opposite o; twice_area =
// |u×w| of the last corner.
template <int D>
inline void triangle_cotangents(const Eigen::Matrix<double, D, 1> p[3], double degenerate_cot, double cot[3],
                                double e2[3], double *twice_area) {
  double s = 0;
  for (int o = 0; o < 3; ++o) {  // corner o is opposite edge (i, j)
    const Eigen::Matrix<double, D, 1> u = p[(o + 1) % 3] - p[o], w = p[(o + 2) % 3] - p[o];
    s = cross_norm(u, w);  // twice the face area, the same from every corner up to round-off
    cot[o] = s > 0 ? u.dot(w) / s : degenerate_cot;
    e2[o] = (u - w).squaredNorm();
  }
  *twice_area = s;
}

// The triangle's share of L, edge by edge: for the edge (i, j) = (id[o+1],
// id[o+2]) opposite corner o, add(o, i, j, h) with h = clamp(cot[o])/2 must
// do L_ij -= h, L_ji -= h, L_ii += h, L_jj += h (in that order: the drops'
// results depend on the summation order bit for bit).
template <class Add>
inline void triangle_edge_weights(const int id[3], const double cot[3], double clamp, Add &&add) {
  for (int o = 0; o < 3; ++o) add(o, id[(o + 1) % 3], id[(o + 2) % 3], 0.5 * std::clamp(cot[o], -clamp, clamp));
}

// L of a 3D mesh (V (n,3) [mm], F (m,3)) as values on t's CSR pattern (t built
// from F): val[q] belongs to (row i, column t.lap_col[q]). areas (optional):
// the mixed Voronoi areas of geometry/surface_measures.h from the same
// corner loop [mm²] (the lumped mass matrix M).
void cotangent_laplacian_values(const RowMatX3d &V, const RowMatX3i &F, const MeshTopology &t, double clamp,
                                std::vector<double> &val, Eigen::VectorXd *areas = nullptr);

// Those values as an (n,n) sparse matrix (column-major; L is symmetric, so
// the CSR pattern of t serves as its CSC pattern).
SpMat cotangent_laplacian_matrix(const MeshTopology &t, const std::vector<double> &val);

// Y = L X for X (n,3) on t's pattern.
void laplacian_multiply(const MeshTopology &t, const std::vector<double> &val, const RowMatX3d &X, RowMatX3d &Y);

// L of a 2D mesh (V2 (n,2) [mm], F (m,3) int32), assembled from triplets.
SpMat cotangent_laplacian_2d(const double *V2, int n, const int32_t *F, int m, double clamp);

}  // namespace geometry
