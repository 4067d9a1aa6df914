// Solids the drops touch (thesis §2.3.1, §2.5): half-spaces bounded by a
// plane, solid boxes, arbitrary closed triangle meshes (MeshBVH, exact
// closest point and pseudonormal sign), and blades: rounded oriented boxes
// (a capsule is a blade with two zero half-extents) that a user moves between
// steps, the wiper of the rain-on-glass scene (§2.5, Fig 2.17). Each solid
// has a velocity v_s (eq 2.1); positions mm, velocities mm/s.
#pragma once
#include <Eigen/Core>
#include <memory>
#include <vector>

#include "geometry/closest_point_bvh.h"

namespace drops {

struct SolidContact {
  double distance = 0;               // signed distance [mm], negative inside the solid
  Eigen::Vector3d point{0, 0, 0};    // closest point on the solid surface [mm]
  Eigen::Vector3d normal{0, 0, 1};   // unit outward solid normal at `point`
  Eigen::Vector3d velocity{0, 0, 0};  // solid velocity v_s [mm/s]
};

struct DropSolids {
  struct Plane {  // solid where (x - point)·normal < 0
    Eigen::Vector3d point, normal, velocity;
  };
  struct Box {  // solid axis-aligned box [lo, hi]
    Eigen::Vector3d lo, hi, velocity;
  };
  struct Mesh {  // closed outward-oriented triangle mesh
    std::shared_ptr<geometry::MeshBVH> bvh;
    Eigen::Vector3d velocity;
  };
  // Rounded oriented box: every point within `rounding` of the box
  // {center + axes * q : |q_k| <= half[k]}. axes: orthonormal columns (the
  // blade's length, thickness and height directions). Translates only.
  struct Blade {
    Eigen::Vector3d center;
    Eigen::Matrix3d axes;
    Eigen::Vector3d half;
    double rounding = 0;
    Eigen::Vector3d velocity;
    // Signed distance [mm] of x, with the closest surface point and the unit
    // outward normal there.
    double signed_distance(const Eigen::Vector3d &x, Eigen::Vector3d &point, Eigen::Vector3d &normal) const;
  };
  std::vector<Plane> planes;
  std::vector<Box> boxes;
  std::vector<Mesh> meshes;
  std::vector<Blade> blades;

  bool empty() const { return planes.empty() && boxes.empty() && meshes.empty() && blades.empty(); }

  // Kinematics of a user-driven solid between two steps: blade k moves towards
  // `target` (its new centre [mm]) by at most `max_step` [mm] (<= 0: no bound)
  // and gets the velocity v_s = Δcentre / dt [mm/s] that eq 2.1 gives the
  // vertices it touches in the coming step. The bound keeps the blade from
  // passing through a drop vertex in one step (a vertex deeper than the
  // blade's half-thickness would be projected out of its far side: tunnelling).
  // Returns the fraction of the way to the target taken, in (0, 1] (1: reached).
  double move_blade(int k, const Eigen::Vector3d &target, double dt, double max_step);

  // The deepest contact among all solids whose signed distance at x is below
  // `tol` [mm] (tol > 0 so that a vertex resting exactly on a surface still
  // counts as touching). Returns false when x touches no solid.
  // hint: per-query face hint for mesh solids (may be null).
  bool contact(const Eigen::Vector3d &x, double tol, SolidContact &out, int *hint = nullptr) const;

  // Signed distance [mm] to the nearest solid of the points P (k,3) [mm]
  // (row-major), negative inside; inf where there is no solid.
  Eigen::VectorXd signed_distances(const double *P, size_t k) const;
};

}  // namespace drops

namespace drops {

struct DropMesh;

// Not in the thesis: the push of a moving blade carried through the drop.
// Eq 2.1 stops only the vertices the blade touches; the surface-only drop has
// no interior to pass that push on to the rest (the same reason as
// rigid_support), so a fast blade would flatten the drop against itself. For
// each drop with vertices within `tol` [mm] of (or inside) blade k at its
// current placement, the part of the blade's velocity along the mean contact
// normal n̄ that the drop's mean velocity v̄ lacks, max(0, (v_s - v̄)·n̄), is
// a displacement dt·max(0, (v_s - v̄)·n̄)·n̄ of every vertex of the drop: the
// drop is carried with the blade. Carried as a displacement, not a velocity:
// nothing in the model (no contact-line friction beyond eq 2.8's hysteresis)
// would stop a drop that kept the blade's momentum when the blade stops.
// Run after move_blade and before the external forces. dt [s].
// Returns the number of drops pushed.
int blade_push(DropMesh &mesh, const DropSolids &solids, int k, double dt, double tol);

}  // namespace drops
