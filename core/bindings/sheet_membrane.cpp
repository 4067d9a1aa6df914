// Python bindings of the elastoplastic membrane element (sheet/elastoplastic_membrane.h):
// per-element stress and von Mises (eq 4.2, 4.4), the plastic update with
// bisection for gamma (eq 4.5-4.7), and single-element energy/gradient/Hessian
// for the finite-difference tests.
#include <stdexcept>
#include <vector>

#include <nanobind/ndarray.h>

#include "bindings/bindings.h"
#include "sheet/elastoplastic_membrane.h"

using namespace sheet;

namespace {

template <typename T, int D>
using Arr = nb::ndarray<const T, nb::ndim<D>, nb::c_contig, nb::device::cpu>;

template <typename T>
nb::ndarray<nb::numpy, T> owned(std::vector<size_t> shape) {
  size_t n = 1;
  for (size_t s : shape) n *= s;
  T *p = new T[n]();
  nb::capsule owner(p, [](void *q) noexcept { delete[] (T *)q; });
  return nb::ndarray<nb::numpy, T>(p, shape.size(), shape.data(), owner);
}

inline Mat22 mat22(const double *p) {
  Mat22 M;
  M << p[0], p[1], p[2], p[3];
  return M;
}

void check(bool ok, const char *what) {
  if (!ok) throw std::invalid_argument(what);
}

}  // namespace

void bind_sheet_membrane(nb::module_ &m) {
  m.def(
      "membrane_element",
      [](Arr<double, 2> X, Arr<double, 2> B, double A0, double ks, double nu) {
        check(X.shape(0) == 3 && X.shape(1) == 3 && B.shape(0) == 2 && B.shape(1) == 2,
              "membrane_element: X (3,3), B (2,2)");
        Material mat{ks, nu};
        Vec9 g;
        Mat9 H;
        Eigen::Vector3d x0(X.data()), x1(X.data() + 3), x2(X.data() + 6);
        double e = element_energy_grad_hess(x0, x1, x2, mat22(B.data()), A0, mat, &g, &H);
        auto ga = owned<double>({9});
        auto Ha = owned<double>({9, 9});
        for (int i = 0; i < 9; ++i) {
          ga.data()[i] = g[i];
          for (int j = 0; j < 9; ++j) Ha.data()[9 * i + j] = H(i, j);
        }
        return nb::make_tuple(e, ga, Ha);
      },
      nb::arg("X"), nb::arg("B"), nb::arg("area0"), nb::arg("ks"), nb::arg("nu"),
      "One membrane element: X (3,3) vertex positions mm, B = Dm^-1 Fp^-1 (2,2), rest area mm^2,\n"
      "ks = Y h0/(1-nu^2) N/mm. Returns (energy N mm, gradient (9,), PSD-projected Hessian (9,9)).");

  m.def(
      "sheet_stress",
      [](Arr<double, 2> x, Arr<int, 2> faces, Arr<double, 3> Dm_inv, Arr<double, 3> Fp, double ks, double nu) {
        const size_t nt = faces.shape(0);
        check(Dm_inv.shape(0) == nt && Fp.shape(0) == nt, "sheet_stress: one Dm_inv and Fp per face");
        auto S = owned<double>({nt, 2, 2});
        auto sv = owned<double>({nt});
        Material mat{ks, nu};
        {
          nb::gil_scoped_release r;
          membrane_stresses(x.data(), faces.data(), (long)nt, Dm_inv.data(), Fp.data(), mat, S.data(), sv.data());
        }
        return nb::make_tuple(S, sv);
      },
      nb::arg("x"), nb::arg("faces"), nb::arg("Dm_inv"), nb::arg("Fp"), nb::arg("ks"), nb::arg("nu"),
      "Stress resultant S (m,2,2) N/mm of eq 4.2 with Fe = F Fp^-1, and von Mises (m,) of eq 4.4.");

  m.def(
      "sheet_plastic_update",
      [](Arr<double, 2> x, Arr<int, 2> faces, Arr<double, 3> Dm_inv, Arr<double, 3> Fp, double ks, double nu,
         double s0, double khard) {
        const size_t nt = faces.shape(0);
        check(Dm_inv.shape(0) == nt && Fp.shape(0) == nt, "sheet_plastic_update: one Dm_inv and Fp per face");
        auto Fp_new = owned<double>({nt, 2, 2});
        auto gamma = owned<double>({nt});
        auto sv = owned<double>({nt});
        auto sy = owned<double>({nt});
        auto yielded = owned<bool>({nt});
        Material mat{ks, nu};
        {
          nb::gil_scoped_release r;
          plastic_updates(x.data(), faces.data(), (long)nt, Dm_inv.data(), Fp.data(), mat, s0, khard, Fp_new.data(),
                          gamma.data(), sv.data(), sy.data(), yielded.data());
        }
        return nb::make_tuple(Fp_new, gamma, sv, sy, yielded);
      },
      nb::arg("x"), nb::arg("faces"), nb::arg("Dm_inv"), nb::arg("Fp"), nb::arg("ks"), nb::arg("nu"),
      nb::arg("yield_resultant"), nb::arg("hardening_resultant"),
      "Plastic update of §4.3.1.2 for every triangle past yield (eq 4.4-4.7, gamma by bisection).\n"
      "yield_resultant = sigma_0 h0, hardening_resultant = K h0 (N/mm).\n"
      "Returns (Fp_new (m,2,2), gamma (m,), sigma_v (m,), sigma_y (m,), yielded (m,) bool).");
}
