// Python bindings of the printed pattern's per-pixel kernels (sheet/pattern_pixel_map.h).
#include <array>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <tuple>
#include <vector>

#include <nanobind/ndarray.h>
#include <nanobind/stl/array.h>
#include <nanobind/stl/tuple.h>

#include "bindings/bindings.h"
#include "bindings/ndarray_args.h"
#include "sheet/pattern_pixel_map.h"

namespace {

void check_faces(const int32_t *F, int64_t m, int64_t n, const char *fn) {
  for (int64_t i = 0; i < 3 * m; ++i)
    if (F[i] < 0 || F[i] >= n)
      throw std::invalid_argument(std::string(fn) + ": face " + std::to_string(i / 3) +
                                  " has vertex index " + std::to_string(F[i]) + " outside [0, " +
                                  std::to_string(n) + ")");
}

}  // namespace

void bind_pattern_map(nb::module_ &m) {
  using fabsim_args::array_arg;
  using fabsim_args::array_arg_any;
  using Vec2In = std::array<double, 2>;  // accepts lists, tuples and arrays

  m.def("locate_pixels",
        [](nb::handle V2_, nb::handle F_, Vec2In origin, double pixel_mm, int width, int height) {
          const auto V2 = array_arg<double>(V2_, "V2", {-1, 2});
          const auto F = array_arg<int32_t>(F_, "F", {-1, 3});
          if (!(pixel_mm > 0) || !std::isfinite(pixel_mm))
            throw std::invalid_argument("locate_pixels: pixel_mm must be > 0");
          if (width < 0 || height < 0) throw std::invalid_argument("locate_pixels: negative image size");
          const int n = int(V2.shape(0)), nf = int(F.shape(0));
          check_faces(F.data(), nf, n, "locate_pixels");
          const double ox = origin[0], oy = origin[1];
          const size_t npx = (size_t)width * height;
          int32_t *tri = new int32_t[npx];
          double *bary = new double[3 * npx];
          {
            nb::gil_scoped_release release;
            sheet::locate_pixels(V2.data(), n, F.data(), nf, ox, oy, pixel_mm, width, height, tri, bary);
          }
          const size_t H = (size_t)height, W = (size_t)width;
          return std::make_tuple(
              nb::ndarray<nb::numpy, int32_t, nb::ndim<2>>(tri, {H, W}, fabsim_args::owner_of(tri)),
              nb::ndarray<nb::numpy, double, nb::ndim<3>>(bary, {H, W, 3}, fabsim_args::owner_of(bary)));
        },
        nb::arg("V2"), nb::arg("F"), nb::arg("origin"), nb::arg("pixel_mm"), nb::arg("width"),
        nb::arg("height"),
        "Find, for every pixel centre of a flat sheet, its triangle and barycentrics.\n"
        "V2 (n,2) float64 [mm], F (m,3) int32, origin (2,) [mm], pixel_mm [mm].\n"
        "Pixel (r, c) has its centre at (origin[0]+(c+0.5)*pixel_mm,\n"
        "origin[1]+(r+0.5)*pixel_mm): row 0 is the smallest y (flip for images).\n"
        "Returns (tri (height,width) int32, -1 where no triangle;\n"
        "bary (height,width,3) float64, 0 where tri is -1). A centre on a shared\n"
        "edge or vertex goes to the smallest triangle index.");

  m.def("interpolate_on_triangles",
        [](nb::handle X_, nb::handle F_, nb::handle tri_, nb::handle bary_) {
          const auto X = array_arg<double>(X_, "X", {-1, -1});
          const auto F = array_arg<int32_t>(F_, "F", {-1, 3});
          const auto tri = array_arg_any<int32_t>(tri_, "tri");
          const auto bary = array_arg_any<double>(bary_, "bary");
          const int64_t n = (int64_t)X.shape(0), d = (int64_t)X.shape(1), nf = (int64_t)F.shape(0);
          const int64_t k = (int64_t)tri.size();
          if (bary.ndim() != tri.ndim() + 1 || bary.shape(bary.ndim() - 1) != 3)
            throw std::invalid_argument("interpolate_on_triangles: bary must have shape tri.shape + (3,)");
          for (size_t a = 0; a < tri.ndim(); ++a)
            if (bary.shape(a) != tri.shape(a))
              throw std::invalid_argument("interpolate_on_triangles: bary must have shape tri.shape + (3,)");
          check_faces(F.data(), nf, n, "interpolate_on_triangles");
          const int32_t *T = tri.data();
          for (int64_t i = 0; i < k; ++i)
            if (T[i] >= nf)
              throw std::invalid_argument("interpolate_on_triangles: tri " + std::to_string(T[i]) +
                                          " >= number of faces " + std::to_string(nf));
          double *out = new double[(size_t)(k * d)];
          {
            nb::gil_scoped_release release;
            sheet::interpolate_on_triangles(X.data(), d, F.data(), T, bary.data(), k, out);
          }
          std::vector<size_t> shape(tri.ndim() + 1);
          for (size_t a = 0; a < tri.ndim(); ++a) shape[a] = tri.shape(a);
          shape[tri.ndim()] = (size_t)d;
          return nb::ndarray<nb::numpy, double>(out, shape.size(), shape.data(), fabsim_args::owner_of(out));
        },
        nb::arg("X"), nb::arg("F"), nb::arg("tri"), nb::arg("bary"),
        "Evaluate per-vertex data X (n,d) at barycentric points: tri (k,) int32 face\n"
        "per point, bary (k,3). Returns (k,d); rows with tri < 0 are NaN. tri may\n"
        "have any shape S with bary of shape S+(3,); the result is then S+(d,).");
}
