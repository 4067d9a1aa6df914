// Python bindings of the closest-point / signed-distance AABB tree
// (geometry/closest_point_bvh.h).
#include <cstdint>
#include <limits>
#include <tuple>

#include <nanobind/eigen/dense.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/tuple.h>

#include "bindings/bindings.h"
#include "bindings/ndarray_args.h"
#include "geometry/closest_point_bvh.h"

using geometry::MeshBVH;

namespace {
using fabsim_args::array_arg;
using RowMatX3d = MeshBVH::RowMatX3d;

Eigen::Map<const RowMatX3d> as_points(const fabsim_args::CArray<double> &P) {
  return Eigen::Map<const RowMatX3d>(P.data(), (Eigen::Index)P.shape(0), 3);
}
}  // namespace

void bind_mesh_bvh(nb::module_ &m) {
  nb::class_<MeshBVH>(m, "MeshBVH",
      "AABB tree over a triangle mesh for exact closest points and signed distance.\n\n"
      "V: (n,3) float64 vertex positions [mm]; F: (m,3) int32 vertex indices.\n"
      "The arrays are copied. Signed distance is negative inside and is only\n"
      "meaningful for a closed, consistently oriented mesh with outward normals.")
      .def("__init__",
           [](MeshBVH *self, nb::handle V_, nb::handle F_) {
             const auto V = array_arg<double>(V_, "V", {-1, 3});
             const auto F = array_arg<int32_t>(F_, "F", {-1, 3});
             Eigen::Map<const MeshBVH::RowMatX3i> Fm(F.data(), (Eigen::Index)F.shape(0), 3);
             auto Vm = as_points(V);
             nb::gil_scoped_release release;
             new (self) MeshBVH(Vm, Fm);
           },
           nb::arg("V"), nb::arg("F"))
      .def_prop_ro("n_vertices", &MeshBVH::n_vertices)
      .def_prop_ro("n_faces", &MeshBVH::n_faces)
      .def("closest_points",
           [](const MeshBVH &bvh, nb::handle P_) {
             const auto P = array_arg<double>(P_, "P", {-1, 3});
             Eigen::VectorXd dist;
             Eigen::VectorXi face;
             RowMatX3d bary, point;
             {
               auto Pm = as_points(P);
               nb::gil_scoped_release release;
               geometry::closest_points(bvh, Pm, dist, face, bary, point);
             }
             return std::make_tuple(std::move(dist), std::move(face), std::move(bary), std::move(point));
           },
           nb::arg("P"),
           "Closest points on the mesh for P (k,3) [mm].\n"
           "Returns (dist (k,) unsigned [mm], face (k,) int32, bary (k,3), point (k,3)),\n"
           "point = sum_i bary[:,i] * V[F[face,i]]. Ties go to the smaller face index.\n"
           "Rows with a non-finite query get dist=inf, face=-1.")
      .def("signed_distance",
           [](const MeshBVH &bvh, nb::handle P_) {
             const auto P = array_arg<double>(P_, "P", {-1, 3});
             Eigen::VectorXd d;
             {
               auto Pm = as_points(P);
               nb::gil_scoped_release release;
               d = geometry::signed_distances(bvh, Pm);
             }
             return d;
           },
           nb::arg("P"),
           "Signed distance (k,) [mm] of P (k,3), negative inside; sign from the\n"
           "angle-weighted pseudonormal of the closest face/edge/vertex. Valid for a\n"
           "closed, consistently oriented mesh with outward normals. NaN for a\n"
           "non-finite query or an empty mesh.")
      .def("first_ray_hits",
           [](const MeshBVH &bvh, nb::handle O_, nb::handle D_, double t_min, double t_max) {
             const auto O = array_arg<double>(O_, "origins", {-1, 3});
             const auto D = array_arg<double>(D_, "directions", {(int64_t)O.shape(0), 3});
             Eigen::VectorXd t;
             Eigen::VectorXi face;
             {
               auto Om = as_points(O);
               auto Dm = as_points(D);
               nb::gil_scoped_release release;
               geometry::first_ray_hits(bvh, Om, Dm, t_min, t_max, t, face);
             }
             return std::make_tuple(std::move(t), std::move(face));
           },
           nb::arg("origins"), nb::arg("directions"), nb::arg("t_min") = 0.0,
           nb::arg("t_max") = std::numeric_limits<double>::infinity(),
           "First hits of the rays origins (k,3) [mm] + t directions (k,3), t_min < t < t_max\n"
           "(a finite t_max prunes the tree: segment queries are cheap).\n"
           "Returns (t (k,), face (k,) int32): inf / -1 where a ray meets nothing. Both\n"
           "sides of a face count; a face seen exactly edge-on is not hit.");
}
