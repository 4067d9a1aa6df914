// Python bindings of the Stokes film (film/stokes_film.h, §3.3.2, eq 3.2).
#include <cstdint>
#include <stdexcept>
#include <tuple>

#include <nanobind/eigen/dense.h>
#include <nanobind/eigen/sparse.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/tuple.h>

#include "bindings/bindings.h"
#include "bindings/ndarray_args.h"
#include "film/stokes_film.h"

void bind_film_stokes(nb::module_ &m) {
  using fabsim_args::array_arg;

  m.def(
      "laplace_p1_dirichlet",
      [](nb::handle V2_, nb::handle F_, nb::handle idx_, nb::handle val_) {
        const auto V2 = array_arg<double>(V2_, "V2", {-1, 2});
        const auto F = array_arg<int32_t>(F_, "F", {-1, 3});
        const auto idx = array_arg<int32_t>(idx_, "fixed", {-1});
        const auto val = array_arg<double>(val_, "values", {-1, -1});
        const int n = (int)V2.shape(0), nf = (int)F.shape(0), nb_ = (int)idx.shape(0);
        const int d = (int)val.shape(1);
        if ((int)val.shape(0) != nb_)
          throw std::invalid_argument("laplace_p1_dirichlet: values must have one row per fixed vertex");
        film::StokesSolution s;
        {
          nb::gil_scoped_release release;
          s = film::laplace_p1_dirichlet(V2.data(), n, F.data(), nf, idx.data(), nb_, val.data(), d);
        }
        return std::make_tuple(std::move(s.U), s.residual, s.n_free);
      },
      nb::arg("V2"), nb::arg("F"), nb::arg("fixed"), nb::arg("values"),
      "Solve ∇²u = 0 (P1 FEM, eq 3.2) with Dirichlet data, every column of `values`\n"
      "being one component.\n"
      "V2 (n,2) float64 [mm], F (m,3) int32, fixed (k,) int32 vertex ids, values (k,d)\n"
      "float64 (e.g. mm/s). Vertices in no triangle are set to 0.\n"
      "Returns (U (n,d), relative residual max|K_ff u_f - b|/max|b|, number of free vertices).");

  m.def(
      "laplace_p1_stiffness",
      [](nb::handle V2_, nb::handle F_) {
        const auto V2 = array_arg<double>(V2_, "V2", {-1, 2});
        const auto F = array_arg<int32_t>(F_, "F", {-1, 3});
        const int n = (int)V2.shape(0), nf = (int)F.shape(0);
        for (int64_t i = 0; i < 3 * (int64_t)nf; ++i)
          if (F.data()[i] < 0 || F.data()[i] >= n)
            throw std::invalid_argument("laplace_p1_stiffness: face index out of range");
        film::SpMat K = film::p1_stiffness(V2.data(), n, F.data(), nf);
        return K;
      },
      nb::arg("V2"), nb::arg("F"),
      "The P1 stiffness matrix (n,n) (cotangent Laplacian, positive semi-definite) of\n"
      "a 2D mesh, as a scipy.sparse CSC matrix: for checks and energy norms.");
}
