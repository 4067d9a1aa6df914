// Per-face and per-vertex measures of a triangle mesh: area-scaled face
// normals, area-weighted unit vertex normals, and the mixed Voronoi vertex
// areas of Meyer, Desbrun, Schröder & Barr 2003 (the thesis' ref [141]), which
// sum to the surface area and are the lumped mass matrix M of eq 2.5-2.11.
//
// Inputs: V (n,3) positions [mm], F (m,3) vertex indices, consistently
// oriented (normals follow the counter-clockwise side).
#pragma once
#include "geometry/mesh_types.h"

namespace geometry {

// (m,3) face normals scaled by twice the face area (cross product of two edges) [mm²].
RowMatX3d face_normals_x2(const RowMatX3d &V, const RowMatX3i &F);

// (n,3) unit vertex normals, area-weighted average of the incident face normals
// (zero rows for vertices without area).
RowMatX3d vertex_normals(const RowMatX3d &V, const RowMatX3i &F);

// (n) mixed Voronoi areas [mm²]: the Voronoi region of each corner of an
// acute triangle, else a half (obtuse corner) or a quarter of its area.
Eigen::VectorXd mixed_areas(const RowMatX3d &V, const RowMatX3i &F);

}  // namespace geometry
