// The undercut map of a placed mold (thermoforming §4.3.2: the sheet comes
// down vertically from above onto the mold standing on the bed).
//
// A sheet coming straight down can only touch a mold point that it can see
// from above: a point is UNDERCUT when it stands above the bed and either its
// outward normal points down or a vertical ray from it upwards meets the mold
// again (mold overhangs it: under a belly, under a mushroom's cap, the inner
// side of a leg below the body). For a closed mesh with outward normals the
// two tests agree on every down-facing face; the normal test also covers open
// shells. A function of the placed mold alone: usable before any run (to
// choose the mold's orientation with the least undercut).
//
// Each face is sampled at its centroid and three interior points (barycentric
// (2/3, 1/6, 1/6) and its permutations), each standing for a quarter of its
// area, so a face half under an overhang counts about half.
#pragma once
#include <Eigen/Core>

#include "geometry/closest_point_bvh.h"

namespace sheet {

// bvh: the placed mold, V [mm] with z up, outward normals. bed_z [mm]: the
// bed's height; tol [mm]: a sample less than tol above the bed stands on it,
// and rays start tol off the surface.
// Outputs per face (m,): undercut = fraction of its samples that are undercut,
// above_bed = fraction of its samples above the bed (both in [0, 1]; times
// the face's area they give areas in mm^2).
void mold_undercut(const geometry::MeshBVH &bvh, double bed_z, double tol, Eigen::VectorXd &undercut,
                   Eigen::VectorXd &above_bed);

}  // namespace sheet
