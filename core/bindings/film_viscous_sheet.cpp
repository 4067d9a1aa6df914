// Python bindings of the viscous sheet of the floating film (film/viscous_sheet.h,
// §3.3.3, eq 3.3-3.5).
#include <cstdint>
#include <tuple>

#include <nanobind/eigen/dense.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/tuple.h>

#include "bindings/bindings.h"
#include "bindings/ndarray_args.h"
#include "film/viscous_sheet.h"

void bind_film_viscous(nb::module_ &m) {
  using fabsim_args::array_arg;

  m.def(
      "viscous_sheet_step",
      [](nb::handle X_, nb::handle F_, nb::handle h_, nb::handle U0_, nb::handle fixed_, nb::handle ub_, double dt,
         double Y, double nu, double rho_kg_m3, double tol, int max_iter) {
        const auto X = array_arg<double>(X_, "X", {-1, 2});
        const auto Fa = array_arg<int32_t>(F_, "F", {-1, 3});
        const int n = (int)X.shape(0), m_ = (int)Fa.shape(0);
        const auto h = array_arg<double>(h_, "h", {m_});
        const auto U0 = array_arg<double>(U0_, "U0", {n, 2});
        const auto fixed = array_arg<int32_t>(fixed_, "fixed", {-1});
        const int nb_ = (int)fixed.shape(0);
        const auto ub = array_arg<double>(ub_, "values", {nb_, 2});
        film::ViscousStep r;
        {
          nb::gil_scoped_release release;
          r = film::viscous_sheet_step(X.data(), n, Fa.data(), m_, h.data(), U0.data(), fixed.data(), nb_, ub.data(),
                                       dt, Y, nu, rho_kg_m3, tol, max_iter);
        }
        return std::make_tuple(std::move(r.U), r.iterations, r.relative_gradient, r.converged);
      },
      nb::arg("X"), nb::arg("F"), nb::arg("h"), nb::arg("U0"), nb::arg("fixed"), nb::arg("values"), nb::arg("dt"),
      nb::arg("youngs_modulus"), nb::arg("poisson"), nb::arg("density"), nb::arg("tol") = 1e-9,
      nb::arg("max_iter") = 30,
      "One implicit Euler step of the viscous sheet (eq 3.3-3.5, Green strain,\n"
      "Stokes-Rayleigh rest state = X).\n"
      "X (n,2) [mm] film vertices at the step's start, F (m,3) int32, h (m,) thickness\n"
      "per triangle [mm], U0 (n,2) [mm/s] velocity carried from the last step (inertia\n"
      "and initial guess), fixed (k,) int32 Dirichlet vertices with velocities values\n"
      "(k,2) [mm/s] (eq 3.1 on Γs, 0 on Γv), dt [s], youngs_modulus [MPa], poisson,\n"
      "density [kg/m³]; Newton stops at |grad| <= tol |grad_0|.\n"
      "Returns (U (n,2) [mm/s] = displacement/dt, Newton iterations, final relative\n"
      "gradient, converged).");
}
