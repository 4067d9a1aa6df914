// Python bindings of the film's pixel map φ (film/pixel_map.h, §3.3.6).
#include <algorithm>
#include <cstdint>
#include <stdexcept>
#include <tuple>

#include <nanobind/ndarray.h>
#include <nanobind/stl/tuple.h>

#include "bindings/bindings.h"
#include "bindings/ndarray_args.h"
#include "film/pixel_map.h"

void bind_film_pixel_map(nb::module_ &m) {
  using fabsim_args::array_arg;
  using U8Array = nb::ndarray<const uint8_t, nb::c_contig, nb::device::cpu>;

  m.def(
      "film_lattice_to_pixels",
      [](const geometry::MeshBVH &bvh, nb::handle node_status_, nb::handle node_point_, nb::handle node_face_,
         nb::handle node_bary_, double x0, double y0, double sx, double sy, double ox, double oy, double pixel,
         int rows, int cols, double max_edge) {
        const auto st = array_arg<int32_t>(node_status_, "node_status", {-1, -1});
        const int ny = (int)st.shape(0), nx = (int)st.shape(1);
        const auto pt = array_arg<double>(node_point_, "node_point", {ny, nx, 3});
        const auto fc = array_arg<int32_t>(node_face_, "node_face", {ny, nx});
        const auto bc = array_arg<double>(node_bary_, "node_bary", {ny, nx, 3});
        if (nx < 2 || ny < 2) throw std::invalid_argument("film_lattice_to_pixels: the lattice needs 2x2 nodes");
        if (!(sx > 0 && sy > 0 && pixel > 0 && rows > 0 && cols > 0 && max_edge > 0))
          throw std::invalid_argument("film_lattice_to_pixels: spacings, pixel size and max_edge must be > 0");
        const int64_t k = (int64_t)rows * cols;
        uint8_t *status = new uint8_t[k];
        double *point = new double[3 * k];
        int32_t *face = new int32_t[k];
        double *bary = new double[3 * k];
        {
          nb::gil_scoped_release release;
          film::lattice_to_pixels(bvh, {st.data(), pt.data(), fc.data(), bc.data(), nx, ny, x0, y0, sx, sy}, ox, oy,
                                  pixel, rows, cols, max_edge, {status, point, face, bary});
        }
        const size_t R = (size_t)rows, C = (size_t)cols;
        return std::make_tuple(
            nb::ndarray<nb::numpy, uint8_t, nb::ndim<2>>(status, {R, C}, fabsim_args::owner_of(status)),
            nb::ndarray<nb::numpy, double, nb::ndim<3>>(point, {R, C, 3}, fabsim_args::owner_of(point)),
            nb::ndarray<nb::numpy, int32_t, nb::ndim<2>>(face, {R, C}, fabsim_args::owner_of(face)),
            nb::ndarray<nb::numpy, double, nb::ndim<3>>(bary, {R, C, 3}, fabsim_args::owner_of(bary)));
      },
      nb::arg("bvh"), nb::arg("node_status"), nb::arg("node_point"), nb::arg("node_face"), nb::arg("node_bary"),
      nb::arg("x0"), nb::arg("y0"), nb::arg("sx"), nb::arg("sy"), nb::arg("ox"), nb::arg("oy"), nb::arg("pixel"),
      nb::arg("rows"), nb::arg("cols"), nb::arg("max_edge"),
      "Pixel map φ from a tracked lattice (§3.3.6).\n"
      "bvh: the object's MeshBVH. Lattice (ny,nx): node (j,i) started at film\n"
      "(x0 + i*sx, y0 + j*sy) [mm]; node_status int32 (0 floating, 1 landed, 3 lost\n"
      "or off the film), node_point (ny,nx,3) [mm] landing points, node_face (ny,nx)\n"
      "int32, node_bary (ny,nx,3) their faces and barycentrics. Pixels: rows x cols,\n"
      "centre of (r,c) at (ox + (c+0.5)*pixel, oy + (r+0.5)*pixel) [mm]. max_edge [mm]:\n"
      "largest 3D distance between the landing points of an interpolated triangle.\n"
      "Returns (status (rows,cols) uint8: 0 floating, 1 landed, 3 lost, 4 needs its\n"
      "own particle; point (rows,cols,3) [mm, NaN unless landed]; face (rows,cols)\n"
      "int32 (-1); bary (rows,cols,3)).");

  m.def(
      "film_texture_colours",
      [](nb::handle face_, nb::handle bary_, nb::handle corner_uv_, U8Array tex) {
        const auto face = array_arg<int32_t>(face_, "face", {-1});
        const int64_t k = (int64_t)face.shape(0);
        const auto bary = array_arg<double>(bary_, "bary", {k, 3});
        const auto uv = array_arg<double>(corner_uv_, "corner_uv", {-1, 3, 2});
        if (tex.ndim() != 3 || tex.shape(2) != 3) throw std::invalid_argument("film_texture_colours: texture must be (H,W,3) uint8");
        const int64_t H = (int64_t)tex.shape(0), W = (int64_t)tex.shape(1), m_ = (int64_t)uv.shape(0);
        if (H < 1 || W < 1) throw std::invalid_argument("film_texture_colours: empty texture");
        uint8_t *out = new uint8_t[std::max<int64_t>(3 * k, 1)];
        {
          nb::gil_scoped_release release;
          film::texture_colours(face.data(), bary.data(), k, uv.data(), m_, tex.data(), H, W, out);
        }
        return nb::ndarray<nb::numpy, uint8_t, nb::ndim<2>>(out, {(size_t)k, 3}, fabsim_args::owner_of(out));
      },
      nb::arg("face"), nb::arg("bary"), nb::arg("corner_uv"), nb::arg("texture"),
      "Texture colours at surface points: face (k,) int32, bary (k,3), corner_uv (m,3,2)\n"
      "per face-corner UV (v = 1 at image row 0), texture (H,W,3) uint8, repeated\n"
      "outside [0,1]. Returns (k,3) uint8 (bilinear, rounded); face -1 gives white.");
}
