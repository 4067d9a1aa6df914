// Python bindings of the quasi-static forming step (sheet/quasistatic_forming_step.h,
// sheet/forming_potential.h):
// NewtonSettings, sheet_equilibrium, sheet_energy and swept_volume.
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include "bindings/bindings.h"
#include "bindings/ndarray_args.h"
#include "sheet/quasistatic_forming_step.h"

using namespace sheet;

namespace {

template <typename T, int D>
using Arr = nb::ndarray<const T, nb::ndim<D>, nb::c_contig, nb::device::cpu>;

nb::dict info_dict(const NewtonInfo &in) {
  nb::dict d;
  d["converged"] = in.converged;
  d["iterations"] = in.iterations;
  d["linear_iterations"] = in.linear_iterations;
  d["line_search_backtracks"] = in.line_search_backtracks;
  d["line_search_residual_judged"] = in.line_search_residual_judged;
  d["regularisations"] = in.regularisations;
  d["grad_norm_initial"] = in.grad_norm_initial;
  d["grad_norm"] = in.grad_norm;
  d["energy"] = in.energy;
  d["energy_initial"] = in.energy_initial;
  d["energy_membrane"] = in.energy_membrane;
  d["energy_contact"] = in.energy_contact;
  d["energy_friction"] = in.energy_friction;
  d["energy_pressure"] = in.energy_pressure;
  d["contacts"] = in.contacts;
  d["energy_self_contact"] = in.energy_self_contact;
  d["self_contact_max_active"] = in.self_contact_max_active;
  d["self_contact_min_distance"] = in.self_contact_min_distance;
  d["self_contact_capped_steps"] = in.self_contact_capped_steps;
  d["self_contact_searches"] = in.self_contact_searches;
  d["time_self_contact_search_s"] = in.time_self_contact_search;
  d["time_self_contact_ccd_s"] = in.time_self_contact_ccd;
  d["time_self_contact_barrier_s"] = in.time_self_contact_barrier;
  d["time_assemble_s"] = in.time_assemble;
  d["time_solve_s"] = in.time_solve;
  d["time_line_search_s"] = in.time_line_search;
  d["residuals"] = in.residuals;
  d["reason"] = in.reason;
  d["worst_vertex"] = in.worst_vertex;
  return d;
}


// A (n,3) numpy array owning a copy of a flat 3n vector.
nb::ndarray<nb::numpy, double, nb::ndim<2>> numpy_n3(const std::vector<double> &v) {
  double *out = new double[v.size()];
  std::copy(v.begin(), v.end(), out);
  nb::capsule owner(out, [](void *p) noexcept { delete[] (double *)p; });
  return nb::ndarray<nb::numpy, double, nb::ndim<2>>(out, {v.size() / 3, 3}, owner);
}

Problem make_problem(const Arr<double, 2> &x, const Arr<int, 2> &faces, const Arr<double, 3> &B,
                     const Arr<double, 1> &area0, const Arr<bool, 1> &fixed, double ks, double nu,
                     const Arr<double, 1> &vertex_area, const Arr<double, 3> &sdf_values,
                     const Arr<double, 1> &sdf_origin, double sdf_h, const Arr<double, 1> &fric_lambda,
                     const Arr<double, 2> &fric_normal, const Arr<double, 2> &fric_anchor,
                     const Arr<int, 2> &hinges, const Arr<double, 1> &hinge_k,
                     const Arr<double, 1> &pressure_weight, const NewtonSettings &settings) {
  Problem P;
  P.n = (int)x.shape(0);
  P.m = (int)faces.shape(0);
  if (x.shape(1) != 3 || faces.shape(1) != 3 || B.shape(0) != (size_t)P.m || B.shape(1) != 2 || B.shape(2) != 2 ||
      area0.shape(0) != (size_t)P.m || fixed.shape(0) != (size_t)P.n || vertex_area.shape(0) != (size_t)P.n)
    throw std::invalid_argument("sheet_equilibrium: array shapes do not match (n,3) x, (m,3) faces");
  P.x0 = x.data();
  P.faces = faces.data();
  P.B = B.data();
  P.area0 = area0.data();
  P.fixed = fixed.data();
  P.mat.ks = ks;
  P.mat.nu = nu;
  P.vertex_area = vertex_area.data();
  if (sdf_values.size() > 0) {
    P.sdf.values = sdf_values.data();
    P.sdf.nz = (int)sdf_values.shape(0);
    P.sdf.ny = (int)sdf_values.shape(1);
    P.sdf.nx = (int)sdf_values.shape(2);
    P.sdf.origin = Eigen::Vector3d(sdf_origin.data()[0], sdf_origin.data()[1], sdf_origin.data()[2]);
    P.sdf.h = sdf_h;
  }
  if (fric_lambda.size() == (size_t)P.n && fric_normal.size() == (size_t)3 * P.n &&
      fric_anchor.size() == (size_t)3 * P.n) {
    P.fric_lambda = fric_lambda.data();
    P.fric_normal = fric_normal.data();
    P.fric_anchor = fric_anchor.data();
  }
  if (hinges.size() > 0) {
    if (hinges.shape(1) != 4 || hinge_k.shape(0) != hinges.shape(0))
      throw std::invalid_argument("sheet_equilibrium: hinges (k,4) and hinge_stiffness (k,)");
    P.nh = (int)hinges.shape(0);
    P.hinges = hinges.data();
    P.hinge_k = hinge_k.data();
  }
  if (pressure_weight.size() > 0) {
    if (pressure_weight.shape(0) != (size_t)P.m)
      throw std::invalid_argument("sheet_equilibrium: pressure_weight must be (m,) or empty");
    P.pressure_weight = pressure_weight.data();
  }
  P.s = settings;
  P.sdf.order = settings.sdf_order == 3 ? 3 : 1;
  return P;
}

}  // namespace

// The arguments of sheet_equilibrium and sheet_energy (one problem, two uses).
#define SHEET_PROBLEM_ARGS                                                                                     \
  nb::arg("x"), nb::arg("faces"), nb::arg("B"), nb::arg("area0"), nb::arg("fixed"), nb::arg("ks"), nb::arg("nu"), \
      nb::arg("vertex_area"), nb::arg("sdf_values"), nb::arg("sdf_origin"), nb::arg("sdf_h"),                   \
      nb::arg("friction_lambda"), nb::arg("friction_normal"), nb::arg("friction_anchor"), nb::arg("hinges"),    \
      nb::arg("hinge_stiffness"), nb::arg("pressure_weight"), nb::arg("settings")

void bind_quasistatic(nb::module_ &m) {
  nb::class_<NewtonSettings>(m, "NewtonSettings", "Settings of one quasi-static Newton solve (units mm, N).")
      .def(nb::init<>())
      .def_rw("max_iterations", &NewtonSettings::max_iterations)
      .def_rw("rtol", &NewtonSettings::rtol)
      .def_rw("atol", &NewtonSettings::atol)
      .def_rw("stall_rtol", &NewtonSettings::stall_rtol)
      .def_rw("residual_fallback_rtol", &NewtonSettings::residual_fallback_rtol)
      .def_rw("linear_solver", &NewtonSettings::linear_solver)
      .def_rw("cg_tolerance", &NewtonSettings::cg_tolerance)
      .def_rw("cg_max_iterations", &NewtonSettings::cg_max_iterations)
      .def_rw("max_step", &NewtonSettings::max_step)
      .def_rw("contact_stiffness", &NewtonSettings::contact_stiffness)
      .def_rw("contact_offset", &NewtonSettings::contact_offset)
      .def_rw("sdf_order", &NewtonSettings::sdf_order)
      .def_rw("bed_contact", &NewtonSettings::bed_contact)
      .def_rw("bed_z", &NewtonSettings::bed_z)
      .def_rw("frame_half", &NewtonSettings::frame_half)
      .def_rw("friction_mu", &NewtonSettings::friction_mu)
      .def_rw("friction_eps", &NewtonSettings::friction_eps)
      .def_rw("pressure", &NewtonSettings::pressure)
      .def_rw("self_contact_dhat", &NewtonSettings::self_contact_dhat)
      .def_rw("self_contact_kappa", &NewtonSettings::self_contact_kappa);

  m.def(
      "sheet_equilibrium",
      [](Arr<double, 2> x, Arr<int, 2> faces, Arr<double, 3> B, Arr<double, 1> area0, Arr<bool, 1> fixed,
         double ks, double nu, Arr<double, 1> vertex_area, Arr<double, 3> sdf_values, Arr<double, 1> sdf_origin,
         double sdf_h, Arr<double, 1> fric_lambda, Arr<double, 2> fric_normal, Arr<double, 2> fric_anchor,
         Arr<int, 2> hinges, Arr<double, 1> hinge_k, Arr<double, 1> pressure_weight,
         const NewtonSettings &settings, Arr<double, 2> x_start) {
        Problem P = make_problem(x, faces, B, area0, fixed, ks, nu, vertex_area, sdf_values, sdf_origin, sdf_h,
                                 fric_lambda, fric_normal, fric_anchor, hinges, hinge_k, pressure_weight, settings);
        if (x_start.size() > 0) {
          if (x_start.shape(0) != (size_t)P.n || x_start.shape(1) != 3)
            throw std::invalid_argument("sheet_equilibrium: x_start must be (n,3) or empty");
          P.x0 = x_start.data();
        }
        std::vector<double> xs(x.data(), x.data() + 3 * (size_t)P.n);
        NewtonInfo info;
        {
          nb::gil_scoped_release release;
          info = solve_load_step(P, xs);
        }
        return nb::make_tuple(numpy_n3(xs), info_dict(info));
      },
      SHEET_PROBLEM_ARGS, nb::arg("x_start"),
      "Quasi-static equilibrium of the sheet for one load step (thesis §4.3.2).\n\n"
      "x (n,3) mm start positions (fixed vertices stay where they are); faces (m,3) int32;\n"
      "B (m,2,2) = Dm^-1 Fp^-1 per triangle; area0 (m,) rest areas mm^2; fixed (n,) bool;\n"
      "ks = Y h0/(1-nu^2) N/mm; vertex_area (n,) the M of eq 4.8 (mm^2);\n"
      "sdf_values (nz,ny,nx) signed distance samples (empty: no contact), sdf_origin (3,), sdf_h mm;\n"
      "friction_lambda (n,), friction_normal (n,3), friction_anchor (n,3): the lagged normal force,\n"
      "contact normal and step-start position for eq 4.9 (empty arrays: no friction);\n"
      "hinges (k,4), hinge_stiffness (k,) bending (empty: none); pressure_weight (m,) the load\n"
      "weight w_t of each triangle's pressure, 0 or 1 (empty: all 1); x_start (n,3) the load step's\n"
      "start that the pressure's swept volumes are measured from (empty: x). Where loaded triangles\n"
      "border unloaded ones the pressure force depends on it: a solve continued from a later iterate\n"
      "passes the first start again, or it solves a different problem.\n"
      "Returns (x_new (n,3), info dict: converged, iterations, residuals, energy terms, timings).");

  m.def(
      "sheet_energy",
      [](Arr<double, 2> x, Arr<int, 2> faces, Arr<double, 3> B, Arr<double, 1> area0, Arr<bool, 1> fixed,
         double ks, double nu, Arr<double, 1> vertex_area, Arr<double, 3> sdf_values, Arr<double, 1> sdf_origin,
         double sdf_h, Arr<double, 1> fric_lambda, Arr<double, 2> fric_normal, Arr<double, 2> fric_anchor,
         Arr<int, 2> hinges, Arr<double, 1> hinge_k, Arr<double, 1> pressure_weight,
         const NewtonSettings &settings, Arr<double, 2> x_start) {
        Problem P = make_problem(x, faces, B, area0, fixed, ks, nu, vertex_area, sdf_values, sdf_origin, sdf_h,
                                 fric_lambda, fric_normal, fric_anchor, hinges, hinge_k, pressure_weight, settings);
        if (x_start.size() > 0) {
          if (x_start.shape(0) != (size_t)P.n || x_start.shape(1) != 3)
            throw std::invalid_argument("sheet_energy: x_start must be (n,3) or empty");
          P.x0 = x_start.data();
        }
        std::vector<double> xs(x.data(), x.data() + 3 * (size_t)P.n), g;
        EvalOut ev = forming_potential(P, xs, &g);
        return nb::make_tuple(ev.energy, numpy_n3(g));
      },
      SHEET_PROBLEM_ARGS, nb::arg("x_start"),
      "Total potential Pi(x) (N mm) and its gradient (n,3) over all vertices, same arguments as\n"
      "sheet_equilibrium plus x_start (n,3), the solve's start that the pressure's swept volume\n"
      "is measured from (empty: x itself): for tests and diagnostics.");

  m.def(
      "swept_volume",
      [](nb::handle faces_, nb::handle a_, nb::handle b_) {
        const auto F = fabsim_args::array_arg<int32_t>(faces_, "faces", {-1, 3});
        const auto A = fabsim_args::array_arg<double>(a_, "a", {-1, 3});
        const auto Bx = fabsim_args::array_arg<double>(b_, "b", {-1, 3});
        if (A.shape(0) != Bx.shape(0)) throw std::invalid_argument("swept_volume: a and b must both be (n,3)");
        const size_t m = F.shape(0), n = A.shape(0);
        for (size_t k = 0; k < 3 * m; ++k)
          if (F.data()[k] < 0 || (size_t)F.data()[k] >= n) throw std::invalid_argument("swept_volume: face index out of range");
        double v = 0.0;
        {
          nb::gil_scoped_release release;
          v = swept_volume(F.data(), (long)m, A.data(), Bx.data());
        }
        return v;
      },
      nb::arg("faces"), nb::arg("a"), nb::arg("b"),
      "Signed volume swept by the triangles faces (m,3) int32 moving from positions a (n,3)\n"
      "to b (n,3), mm^3: the sum of each triangle's closed prism (the pressure potential's\n"
      "construction; shared side walls cancel). Negative when the triangles move against\n"
      "their normals.");
}
