// Python bindings of the voxel signed distance field (geometry/signed_distance_grid.h).
#include <array>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <tuple>

#include <nanobind/eigen/dense.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/array.h>
#include <nanobind/stl/tuple.h>

#include "bindings/bindings.h"
#include "bindings/ndarray_args.h"
#include "geometry/signed_distance_grid.h"

using geometry::MeshBVH;
using geometry::SdfGridView;

namespace {
// Small fixed-size inputs as std::array: accepts lists, tuples and arrays.
using Vec3In = std::array<double, 3>;
using RowMatX3d = geometry::RowMatX3d;

Eigen::Vector3d as_vec3(const Vec3In &a) {
  return {a[0], a[1], a[2]};
}
}  // namespace

void bind_sdf_grid(nb::module_ &m) {
  m.def("build_sdf_grid",
        [](const MeshBVH &bvh, Vec3In origin, double h, std::tuple<int, int, int> dims) {
          const auto [nx, ny, nz] = dims;
          if (!(h > 0) || !std::isfinite(h)) throw std::invalid_argument("build_sdf_grid: h must be > 0");
          if (nx < 2 || ny < 2 || nz < 2)
            throw std::invalid_argument("build_sdf_grid: dims must be >= 2 in every direction");
          const Eigen::Vector3d o = as_vec3(origin);
          if (!o.allFinite()) throw std::invalid_argument("build_sdf_grid: origin is not finite");
          const size_t n = (size_t)nx * ny * nz;
          double *buf = new double[n];
          {
            nb::gil_scoped_release release;
            geometry::sample_signed_distance_grid(bvh, o, h, nx, ny, nz, buf);
          }
          return nb::ndarray<nb::numpy, double, nb::ndim<3>>(buf, {(size_t)nz, (size_t)ny, (size_t)nx},
                                                              fabsim_args::owner_of(buf));
        },
        nb::arg("bvh"), nb::arg("origin"), nb::arg("h"), nb::arg("dims"),
        "Sample the signed distance of bvh's mesh on a regular grid.\n"
        "origin (3,) [mm], h voxel size [mm], dims (nx, ny, nz) >= 2.\n"
        "Returns values (nz, ny, nx) float64, values[k,j,i] = sdf(origin + (i,j,k)*h),\n"
        "negative inside (see MeshBVH for when the sign is valid).");

  m.def("sdf_eval",
        [](nb::handle values_, Vec3In origin, double h, nb::handle P_, int order) {
          const auto values = fabsim_args::array_arg<double>(values_, "values", {-1, -1, -1});
          const auto P = fabsim_args::array_arg<double>(P_, "P", {-1, 3});
          if (!(h > 0)) throw std::invalid_argument("sdf_eval: h must be > 0");
          SdfGridView g;
          g.origin = as_vec3(origin);
          g.h = h;
          g.nz = int(values.shape(0));
          g.ny = int(values.shape(1));
          g.nx = int(values.shape(2));
          g.values = values.data();
          g.order = order == 3 ? 3 : 1;
          if (g.empty()) throw std::invalid_argument("sdf_eval: grid must be >= 2 samples in every direction");
          Eigen::VectorXd d;
          RowMatX3d grad;
          {
            Eigen::Map<const RowMatX3d> Pm(P.data(), (Eigen::Index)P.shape(0), 3);
            nb::gil_scoped_release release;
            geometry::eval_signed_distance_grid(g, Pm, d, grad);
          }
          return std::make_tuple(std::move(d), std::move(grad));
        },
        nb::arg("values"), nb::arg("origin"), nb::arg("h"), nb::arg("P"), nb::arg("order") = 1,
        "SDF lookup, trilinear (order=1) or Catmull-Rom tricubic (order=3) (SdfGridView). values (nz,ny,nx), origin (3,) [mm],\n"
        "h [mm], P (k,3) [mm]. Returns (d (k,) [mm], grad (k,3)); grad is the\n"
        "gradient of the interpolant (not normalised). Outside the grid the distance\n"
        "to the grid box is added.");
}
