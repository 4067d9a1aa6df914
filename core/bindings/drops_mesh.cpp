// Python bindings of the drop mesh (drops/drop_mesh.h, thesis §2.2).
#include <cstdint>
#include <stdexcept>
#include <vector>

#include <nanobind/eigen/dense.h>
#include <nanobind/eigen/sparse.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/vector.h>

#include "bindings/bindings.h"
#include "bindings/ndarray_args.h"
#include "drops/drop_mesh.h"

namespace {
using drops::DropMesh;
using drops::RowMatX3d;
using drops::RowMatX3i;
using fabsim_args::array_arg;

RowMatX3d points_arg(nb::handle h, const char *name, Eigen::Index rows) {
  auto a = array_arg<double>(h, name, {rows, 3});
  return Eigen::Map<const RowMatX3d>(a.data(), (Eigen::Index)a.shape(0), 3);
}

Eigen::VectorXi bool_vector(const std::vector<char> &b) {
  Eigen::VectorXi out(b.size());
  for (size_t i = 0; i < b.size(); ++i) out[i] = b[i] ? 1 : 0;
  return out;
}
}  // namespace

void bind_drop_mesh(nb::module_ &m) {
  nb::class_<DropMesh>(m, "DropMesh",
      "All drops of a scene as one closed, outward-oriented triangle mesh (thesis §2.2).\n\n"
      "V: (n,3) float64 positions [mm]; F: (m,3) int32 indices. A drop is a connected\n"
      "component; its rest volume is recorded at construction (set rest_volume to change).\n"
      "Properties return copies; assign whole arrays to change them.")
      .def("__init__",
           [](DropMesh *self, nb::handle V_, nb::handle F_) {
             RowMatX3d V = points_arg(V_, "V", -1);
             auto F = array_arg<int32_t>(F_, "F", {-1, 3});
             Eigen::Map<const RowMatX3i> Fm(F.data(), (Eigen::Index)F.shape(0), 3);
             new (self) DropMesh(V, Fm);
           },
           nb::arg("V"), nb::arg("F"))
      .def_prop_ro("n_vertices", &DropMesh::n_vertices)
      .def_prop_ro("n_faces", &DropMesh::n_faces)
      .def_prop_ro("n_drops", [](const DropMesh &d) { return d.n_drops; })
      .def_prop_rw(
          "V", [](const DropMesh &d) { return d.V; },
          [](DropMesh &d, nb::handle h) { d.V = points_arg(h, "V", d.V.rows()); },
          "(n,3) positions [mm]")
      .def_prop_rw(
          "velocity", [](const DropMesh &d) { return d.vel; },
          [](DropMesh &d, nb::handle h) { d.vel = points_arg(h, "velocity", d.V.rows()); },
          "(n,3) velocities [mm/s]")
      .def_prop_ro("F", [](const DropMesh &d) { return d.F; })
      .def_prop_ro("attached", [](const DropMesh &d) { return bool_vector(d.attached); },
                   "(n) int 1 where the vertex touched a solid in the last external-force step")
      .def_prop_ro("solid_normal", [](const DropMesh &d) { return d.solid_normal; })
      .def_prop_ro("drop_of_vertex",
                   [](const DropMesh &d) {
                     return Eigen::Map<const Eigen::VectorXi>(d.drop_of_vertex.data(),
                                                              (Eigen::Index)d.drop_of_vertex.size())
                         .eval();
                   })
      .def_prop_rw(
          "rest_volume", [](const DropMesh &d) { return d.rest_volume; },
          [](DropMesh &d, const std::vector<double> &v) {
            if ((int)v.size() != d.n_drops) throw std::invalid_argument("rest_volume: one value per drop");
            d.rest_volume = v;
          },
          "per-drop volume the volume correction restores [mm³]")
      .def_prop_ro("rigid_linear", [](const DropMesh &d) { return d.rigid_linear; })
      .def_prop_ro("rigid_angular", [](const DropMesh &d) { return d.rigid_angular; })
      .def("volumes", [](const DropMesh &d) { return drops::drop_volumes(d); },
           "enclosed volume of each drop [mm³]")
      .def("mixed_areas", [](const DropMesh &d) { return geometry::mixed_areas(d.V, d.F); },
           "(n) mixed Voronoi vertex areas [mm²] (the lumped mass matrix M)")
      .def("vertex_normals", [](const DropMesh &d) { return geometry::vertex_normals(d.V, d.F); },
           "(n,3) unit area-weighted vertex normals")
      .def("cotan_laplacian", [](const DropMesh &d) { return drops::cotan_laplacian(d); },
           "(n,n) scipy.sparse cotangent Laplacian L of eq 2.6-2.7 (positive semi-definite)");
}
