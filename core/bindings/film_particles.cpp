// Python bindings of the film's pixel particles (film/pixel_particles.h, §3.3.6).
#include <cstdint>
#include <stdexcept>
#include <tuple>
#include <vector>

#include <nanobind/ndarray.h>
#include <nanobind/stl/tuple.h>

#include "bindings/bindings.h"
#include "bindings/ndarray_args.h"
#include "film/pixel_particles.h"

void bind_film_particles(nb::module_ &m) {
  using fabsim_args::array_arg;
  using MutVec2 = nb::ndarray<double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
  using MutStatus = nb::ndarray<uint8_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;

  m.def(
      "locate_points_2d",
      [](nb::handle V2_, nb::handle F_, nb::handle P_) {
        const auto V2 = array_arg<double>(V2_, "V2", {-1, 2});
        const auto F = array_arg<int32_t>(F_, "F", {-1, 3});
        const auto P = array_arg<double>(P_, "P", {-1, 2});
        const int64_t k = (int64_t)P.shape(0);
        int32_t *tri = new int32_t[(size_t)std::max<int64_t>(k, 1)];
        double *bary = new double[(size_t)std::max<int64_t>(3 * k, 1)];
        {
          const geometry::TriangleGrid grid(V2.data(), (int)V2.shape(0), F.data(), (int)F.shape(0));
          nb::gil_scoped_release release;
          film::locate_points_2d(grid, P.data(), k, tri, bary);
        }
        return std::make_tuple(nb::ndarray<nb::numpy, int32_t, nb::ndim<1>>(tri, {(size_t)k}, fabsim_args::owner_of(tri)),
                               nb::ndarray<nb::numpy, double, nb::ndim<2>>(bary, {(size_t)k, 3}, fabsim_args::owner_of(bary)));
      },
      nb::arg("V2"), nb::arg("F"), nb::arg("P"),
      "Triangle and barycentrics of points in a 2D mesh.\n"
      "V2 (n,2) float64 [mm], F (m,3) int32, P (k,2) [mm]. Returns (tri (k,) int32,\n"
      "-1 outside the mesh; bary (k,3), 0 where tri is -1).");

  m.def(
      "advect_film_particles",
      [](nb::handle V2_, nb::handle F_, nb::handle U_, MutVec2 P, MutVec2 P_prev, MutStatus status, double dt) {
        const auto V2 = array_arg<double>(V2_, "V2", {-1, 2});
        const auto F = array_arg<int32_t>(F_, "F", {-1, 3});
        const auto U = array_arg<double>(U_, "U", {-1, 2});
        const int n = (int)V2.shape(0);
        if ((int)U.shape(0) != n) throw std::invalid_argument("advect_film_particles: U must be (n,2) like V2");
        const int64_t k = (int64_t)P.shape(0);
        if (P.shape(1) != 2 || P_prev.shape(0) != (size_t)k || P_prev.shape(1) != 2 || status.shape(0) != (size_t)k)
          throw std::invalid_argument("advect_film_particles: P, P_prev (k,2) and status (k,) must match");
        if (!(dt >= 0) || !std::isfinite(dt)) throw std::invalid_argument("advect_film_particles: dt must be >= 0");
        std::vector<int64_t> left;
        {
          const geometry::TriangleGrid grid(V2.data(), n, F.data(), (int)F.shape(0));
          nb::gil_scoped_release release;
          left = film::advect_particles(grid, F.data(), U.data(), P.data(), P_prev.data(), status.data(), k, dt);
        }
        int64_t *out = new int64_t[std::max<size_t>(left.size(), 1)];
        std::copy(left.begin(), left.end(), out);
        return nb::ndarray<nb::numpy, int64_t, nb::ndim<1>>(out, {left.size()}, fabsim_args::owner_of(out));
      },
      nb::arg("V2"), nb::arg("F"), nb::arg("U"), nb::arg("P").noconvert(), nb::arg("P_prev").noconvert(),
      nb::arg("status").noconvert(), nb::arg("dt"),
      "One step of the pixel particles (§3.3.6), in place.\n"
      "V2 (n,2) [mm], F (m,3) int32: the film mesh of this step; U (n,2) [mm/s] its\n"
      "velocity; P, P_prev (k,2) float64 C-contiguous [mm]; status (k,) uint8: 0\n"
      "floating, anything else is skipped; dt [s].\n"
      "Each floating particle inside the mesh: P_prev = P, P += dt * u(P). Each one\n"
      "outside it gets status 2 and is not moved (P_prev, P keep the last step's\n"
      "start and end). Returns the sorted indices (int64) of those that left Ω.");
}
