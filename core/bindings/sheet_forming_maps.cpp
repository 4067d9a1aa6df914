// Python bindings of the maps of a forming run: the mold's undercut
// (sheet/mold_undercut.h) and the sheet's webs (sheet/sheet_webs.h).
#include <tuple>

#include <nanobind/eigen/dense.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/tuple.h>

#include "bindings/bindings.h"
#include "bindings/ndarray_args.h"
#include "sheet/mold_undercut.h"
#include "sheet/sheet_webs.h"

using geometry::MeshBVH;

void bind_mold_undercut(nb::module_ &m) {
  m.def(
      "mold_undercut",
      [](const MeshBVH &bvh, double bed_z, double tol) {
        if (!(tol > 0)) throw std::invalid_argument("mold_undercut: need tol > 0");
        Eigen::VectorXd undercut, above;
        {
          nb::gil_scoped_release release;
          sheet::mold_undercut(bvh, bed_z, tol, undercut, above);
        }
        return std::make_tuple(std::move(undercut), std::move(above));
      },
      nb::arg("bvh"), nb::arg("bed_z"), nb::arg("tol"),
      "Undercut map of the placed mold (z up, outward normals) in its MeshBVH.\n"
      "Returns (undercut (m,), above_bed (m,)): per face the fraction of its 4 samples\n"
      "a sheet coming down vertically cannot reach (above the bed and facing down or\n"
      "shadowed by mold above), and the fraction above bed_z + tol [mm].");
}

void bind_sheet_webs(nb::module_ &m) {
  m.def(
      "sheet_web_gaps",
      [](const MeshBVH &formed, nb::handle rest_, double radius, double rest_separation) {
        const auto rest = fabsim_args::array_arg<double>(rest_, "rest", {formed.n_vertices(), 3});
        if (!(radius > 0) || !(rest_separation >= 0))
          throw std::invalid_argument("sheet_web_gaps: need radius > 0 and rest_separation >= 0");
        Eigen::Map<const MeshBVH::RowMatX3d> R(rest.data(), (Eigen::Index)rest.shape(0), 3);
        Eigen::VectorXd gap;
        Eigen::VectorXi partner;
        {
          nb::gil_scoped_release release;
          sheet::sheet_web_gaps(formed, R, radius, rest_separation, gap, partner);
        }
        return std::make_tuple(std::move(gap), std::move(partner));
      },
      nb::arg("formed"), nb::arg("rest"), nb::arg("radius"), nb::arg("rest_separation"),
      "Web gaps of a formed sheet: formed = MeshBVH of the formed sheet (mm), rest (n,3)\n"
      "the same vertices on the flat sheet. Returns (gap (m,) mm, partner (m,) int32):\n"
      "per triangle the distance from its centroid to the nearest point of another part\n"
      "of the sheet (a triangle sharing no vertex, more than rest_separation away on the\n"
      "rest sheet) within radius, inf / -1 when there is none.");
}
