// Where the formed sheet touches itself: the web map of a thermoforming run
// (a fold between legs, under a belly, a web around a thin part; the thesis'
// §4.7 names the missing self-contact as a limitation, and a sheet passing
// through itself shows as two layers closer than the sheet's thickness too).
//
// A sheet triangle lies in a web when its centroid c is within `radius` (about
// 1.5 h0) of another PART of the formed sheet: a point q on a triangle that
// shares no vertex with it and whose place on the flat rest sheet is more than
// `rest_separation` away from c's. The second condition keeps a crease's own
// neighbours out: near a fold line the two sides are close in space because
// they are close on the sheet; in a web the sheet came back to itself from
// far away. (For a fold of opening angle theta the sides count once
// sin(theta/2) < radius / rest_separation; with rest_separation = 2 radius,
// below 60 degrees; a flat hairpin counts except within about rest_separation / 2
// of its fold line.)
#pragma once
#include <Eigen/Core>

#include "geometry/closest_point_bvh.h"

namespace sheet {

// formed: the BVH of the formed sheet (X (n,3) [mm], F (m,3)); rest (n,3) [mm]
// the same vertices on the flat rest sheet; radius, rest_separation [mm].
// Outputs per face (m,): gap = distance [mm] from its centroid to the nearest
// point of another part (inf when none is within radius), partner = that
// point's face (-1: none).
void sheet_web_gaps(const geometry::MeshBVH &formed, const Eigen::Ref<const geometry::MeshBVH::RowMatX3d> &rest,
                    double radius, double rest_separation, Eigen::VectorXd &gap, Eigen::VectorXi &partner);

}  // namespace sheet
