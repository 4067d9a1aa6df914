// Python bindings of the mold depression kernels (sheet/mold_depressions.h, §4.4).
#include <vector>

#include <nanobind/ndarray.h>

#include "bindings/bindings.h"
#include "bindings/ndarray_args.h"
#include "sheet/mold_depressions.h"

namespace {

using fabsim_args::array_arg;
using Grid = nb::ndarray<nb::numpy, double, nb::ndim<2>>;

Grid make_grid(std::vector<double> &&v, size_t ny, size_t nx) {
  auto *p = new std::vector<double>(std::move(v));
  nb::capsule owner(p, [](void *q) noexcept { delete static_cast<std::vector<double> *>(q); });
  return Grid(p->data(), {ny, nx}, owner);
}

}  // namespace

void bind_mold_depressions(nb::module_ &m) {
  m.def(
      "mold_height_map",
      [](nb::handle V_, nb::handle F_, double x0, double y0, double h, int nx, int ny, double bed_z) {
        const auto V = array_arg<double>(V_, "V", {-1, 3});
        const auto F = array_arg<int32_t>(F_, "F", {-1, 3});
        if (!(h > 0) || nx <= 0 || ny <= 0) throw std::invalid_argument("mold_height_map: need h > 0, nx, ny > 0");
        std::vector<double> H;
        {
          nb::gil_scoped_release release;
          H = sheet::height_map(V.data(), F.data(), F.shape(0), x0, y0, h, nx, ny, bed_z);
        }
        return make_grid(std::move(H), ny, nx);
      },
      nb::arg("V"), nb::arg("F"), nb::arg("x0"), nb::arg("y0"), nb::arg("h"), nb::arg("nx"), nb::arg("ny"),
      nb::arg("bed_z"),
      "Top surface of a mesh seen from above: (ny, nx) max z over the cell centres\n"
      "(x0 + (i+0.5) h, y0 + (j+0.5) h), mm; bed_z where no triangle covers a cell.");
  m.def(
      "fill_depressions",
      [](nb::handle H_) {
        const auto H = array_arg<double>(H_, "height", {-1, -1});
        const int ny = (int)H.shape(0), nx = (int)H.shape(1);
        std::vector<double> W;
        {
          nb::gil_scoped_release release;
          W = sheet::priority_flood(H.data(), nx, ny);
        }
        return make_grid(std::move(W), ny, nx);
      },
      nb::arg("height"),
      "Priority-flood depression filling: (ny, nx) the lowest level each cell drains to\n"
      "towards the grid's border through its 8 neighbours (filled - height = standing water).");
}
