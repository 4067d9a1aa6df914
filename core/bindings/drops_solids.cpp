// Python bindings of the solids drops touch (drops/solids.h, thesis §2.3.1, §2.5).
#include <cstdint>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include <nanobind/eigen/dense.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/vector.h>

#include "bindings/bindings.h"
#include "bindings/ndarray_args.h"
#include "drops/drop_mesh.h"
#include "drops/solids.h"

namespace {
using drops::DropSolids;
using fabsim_args::array_arg;

Eigen::Vector3d vec3_arg(nb::handle h, const char *name) {
  auto a = array_arg<double>(h, name, {3});
  return Eigen::Vector3d(a.data()[0], a.data()[1], a.data()[2]);
}
}  // namespace

// The solids themselves: construction and the blade's motion.
void def_solid_shapes(nb::class_<DropSolids> &cls) {
  cls.def(nb::init<>())
      .def(
          "add_plane",
          [](DropSolids &s, nb::handle point, nb::handle normal, nb::handle velocity) {
            Eigen::Vector3d n = vec3_arg(normal, "normal");
            if (!(n.norm() > 0)) throw std::invalid_argument("normal: zero vector");
            s.planes.push_back({vec3_arg(point, "point"), n.normalized(), vec3_arg(velocity, "velocity")});
          },
          nb::arg("point"), nb::arg("normal"), nb::arg("velocity") = std::vector<double>{0, 0, 0},
          "half-space solid below the plane through `point` with outward `normal`")
      .def(
          "add_box",
          [](DropSolids &s, nb::handle lo, nb::handle hi, nb::handle velocity) {
            Eigen::Vector3d a = vec3_arg(lo, "lo"), b = vec3_arg(hi, "hi");
            if (!(b.array() > a.array()).all()) throw std::invalid_argument("box: need lo < hi on every axis");
            s.boxes.push_back({a, b, vec3_arg(velocity, "velocity")});
          },
          nb::arg("lo"), nb::arg("hi"), nb::arg("velocity") = std::vector<double>{0, 0, 0},
          "solid axis-aligned box [lo, hi] [mm]")
      .def(
          "add_mesh",
          [](DropSolids &s, nb::handle V_, nb::handle F_, nb::handle velocity) {
            auto V = array_arg<double>(V_, "V", {-1, 3});
            auto F = array_arg<int32_t>(F_, "F", {-1, 3});
            Eigen::Map<const geometry::MeshBVH::RowMatX3d> Vm(V.data(), (Eigen::Index)V.shape(0), 3);
            Eigen::Map<const geometry::MeshBVH::RowMatX3i> Fm(F.data(), (Eigen::Index)F.shape(0), 3);
            s.meshes.push_back({std::make_shared<geometry::MeshBVH>(Vm, Fm), vec3_arg(velocity, "velocity")});
          },
          nb::arg("V"), nb::arg("F"), nb::arg("velocity") = std::vector<double>{0, 0, 0},
          "closed, outward-oriented triangle mesh solid (V mm, F int indices)")
      .def(
          "add_blade",
          [](DropSolids &s, nb::handle center, nb::handle axes_, nb::handle half_, double rounding,
             nb::handle velocity) {
            auto A = array_arg<double>(axes_, "axes", {3, 3});
            Eigen::Matrix3d R;
            for (int r = 0; r < 3; ++r)
              for (int c = 0; c < 3; ++c) R(r, c) = A.data()[3 * r + c];
            if (!((R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() < 1e-6))
              throw std::invalid_argument("add_blade: axes must be orthonormal columns");
            Eigen::Vector3d h = vec3_arg(half_, "half_extents");
            if (!(h.minCoeff() >= 0) || !(rounding >= 0) || !(h.maxCoeff() + rounding > 0))
              throw std::invalid_argument("add_blade: half-extents and rounding must be >= 0, not all 0");
            s.blades.push_back({vec3_arg(center, "center"), R, h, rounding, vec3_arg(velocity, "velocity")});
            return int(s.blades.size()) - 1;
          },
          nb::arg("center"), nb::arg("axes"), nb::arg("half_extents"), nb::arg("rounding") = 0.0,
          nb::arg("velocity") = std::vector<double>{0, 0, 0},
          "rounded oriented box solid: the points within `rounding` [mm] of the box centre + axes @ q,\n"
          "|q_k| <= half_extents[k] [mm]; axes (3,3) orthonormal columns. A capsule of radius r and\n"
          "length L along u: half_extents (L/2, 0, 0), rounding r. Returns its index k.")
      .def(
          "move_blade",
          [](DropSolids &s, int k, nb::handle target, double dt, double max_step) {
            return s.move_blade(k, vec3_arg(target, "target"), dt, max_step);
          },
          nb::arg("k"), nb::arg("target"), nb::arg("dt"), nb::arg("max_step") = 0.0,
          "move blade k towards `target` (new centre, mm) by at most `max_step` mm (<= 0: no bound);\n"
          "its velocity becomes Δcentre/dt (eq 2.1's v_s). Returns the fraction of the way taken (1: reached).");
}

// Placements for drawing and the signed distance to the solids.
void def_solid_queries(nb::class_<DropSolids> &cls) {
  cls.def(
          "blade",
          [](const DropSolids &s, int k) {
            if (k < 0 || k >= (int)s.blades.size()) throw std::out_of_range("no blade " + std::to_string(k));
            const auto &b = s.blades[k];
            nb::dict d;
            d["center"] = b.center;
            d["axes"] = Eigen::Matrix3d(b.axes);
            d["half_extents"] = b.half;
            d["rounding"] = b.rounding;
            d["velocity"] = b.velocity;
            return d;
          },
          nb::arg("k"), "placement of blade k: center, axes (columns), half_extents, rounding [mm], velocity [mm/s]")
      .def_prop_ro("n_blades", [](const DropSolids &s) { return int(s.blades.size()); })
      .def_prop_ro("n_planes", [](const DropSolids &s) { return int(s.planes.size()); })
      .def_prop_ro("n_boxes", [](const DropSolids &s) { return int(s.boxes.size()); })
      .def_prop_ro("n_meshes", [](const DropSolids &s) { return int(s.meshes.size()); })
      .def(
          "plane",
          [](const DropSolids &s, int k) {
            if (k < 0 || k >= (int)s.planes.size()) throw std::out_of_range("no plane " + std::to_string(k));
            return nb::make_tuple(s.planes[k].point, s.planes[k].normal);
          },
          nb::arg("k"), "(point, unit outward normal) of plane k [mm] (for drawing)")
      .def(
          "box",
          [](const DropSolids &s, int k) {
            if (k < 0 || k >= (int)s.boxes.size()) throw std::out_of_range("no box " + std::to_string(k));
            return nb::make_tuple(s.boxes[k].lo, s.boxes[k].hi);
          },
          nb::arg("k"), "(lo, hi) corners of box k [mm] (for drawing)")
      .def(
          "mesh",
          [](const DropSolids &s, int k) {
            if (k < 0 || k >= (int)s.meshes.size()) throw std::out_of_range("no mesh " + std::to_string(k));
            return nb::make_tuple(geometry::MeshBVH::RowMatX3d(s.meshes[k].bvh->V()), geometry::MeshBVH::RowMatX3i(s.meshes[k].bvh->F()));
          },
          nb::arg("k"), "(V (n,3) mm, F (m,3)) of mesh solid k (for drawing)")
      .def_prop_ro("n_solids",
                   [](const DropSolids &s) {
                     return int(s.planes.size() + s.boxes.size() + s.meshes.size() + s.blades.size());
                   })
      .def(
          "signed_distance",
          [](const DropSolids &s, nb::handle P_) {
            auto P = array_arg<double>(P_, "P", {-1, 3});
            nb::gil_scoped_release r;  // the live view contours the solids off its UI thread
            return s.signed_distances(P.data(), P.shape(0));
          },
          nb::arg("P"), "(k) signed distance to the nearest solid [mm], negative inside (inf: no solid)");
}

void bind_drop_solids(nb::module_ &m) {
  nb::class_<DropSolids> cls(m, "DropSolids",
      "Solids drops rest on or hit: planes (half-spaces), boxes, closed triangle meshes.\n"
      "Positions mm, solid velocities mm/s (constant translation).");
  def_solid_shapes(cls);
  def_solid_queries(cls);
  m.def(
      "drop_blade_push",
      [](drops::DropMesh &mesh, const DropSolids &solids, int k, double dt, double tol) {
        if (!(dt > 0)) throw std::invalid_argument("drop_blade_push: dt must be > 0");
        nb::gil_scoped_release r;
        return drops::blade_push(mesh, solids, k, dt, tol);
      },
      nb::arg("mesh"), nb::arg("solids"), nb::arg("k"), nb::arg("dt"), nb::arg("tol") = 1e-6,
      "Not in the thesis: the push of moving blade k carried through each drop it touches (the\n"
      "drop is moved by dt times the blade's velocity along the mean contact normal that the drop's\n"
      "mean velocity lacks; see drop_solids.h). Run after move_blade, before the external forces.\n"
      "Returns the number of drops pushed.");
}
