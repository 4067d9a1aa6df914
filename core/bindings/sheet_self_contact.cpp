// Python bindings of the sheet's self-contact (sheet/sheet_self_contact.h):
// the barrier with its derivatives (tests), the distance check of a sheet and
// the motion check of moves made outside Newton (sim/thermoforming/sheet_forming.py).
#include <cstdint>
#include <stdexcept>
#include <vector>

#include <nanobind/ndarray.h>

#include "bindings/bindings.h"
#include "bindings/ndarray_args.h"
#include "sheet/sheet_self_contact.h"

using namespace sheet;

namespace {

using fabsim_args::array_arg;
using fabsim_args::owner_of;
using Flags = nb::ndarray<const bool, nb::ndim<1>, nb::c_contig, nb::device::cpu>;

template <class T>
nb::ndarray<nb::numpy, T> numpy_copy(const std::vector<T> &v, std::initializer_list<size_t> shape) {
  T *out = new T[std::max<size_t>(v.size(), 1)];
  std::copy(v.begin(), v.end(), out);
  return nb::ndarray<nb::numpy, T>(out, shape, owner_of(out));
}

// The mesh of x (n,3) and faces (m,3); fixed (n,) or empty.
SelfContactMesh mesh_of(size_t n, const fabsim_args::CArray<int32_t> &F, const Flags &fixed) {
  if (fixed.size() != 0 && fixed.shape(0) != n) throw std::invalid_argument("fixed must be (n,) or empty");
  for (size_t k = 0; k < F.size(); ++k)
    if (F.data()[k] < 0 || (size_t)F.data()[k] >= n) throw std::invalid_argument("faces: index out of range");
  SelfContactMesh M;
  build_self_contact_mesh((int)n, (int)F.shape(0), F.data(), fixed.size() ? fixed.data() : nullptr, M);
  return M;
}

}  // namespace

void bind_sheet_self_contact(nb::module_ &m) {
  m.def(
      "self_contact_barrier",
      [](nb::handle x_, nb::handle f_, Flags fixed, double dhat, double kappa) {
        const auto X = array_arg<double>(x_, "x", {-1, 3});
        const auto F = array_arg<int32_t>(f_, "faces", {-1, 3});
        const size_t n = X.shape(0);
        SelfContactMesh M = mesh_of(n, F, fixed);
        std::vector<double> g(3 * n, 0.0);
        std::vector<Eigen::Triplet<double, int>> H;
        std::vector<int> free_id(n);
        for (size_t i = 0; i < n; ++i) free_id[i] = (M.fixed && M.fixed[i]) ? -1 : (int)i;
        BarrierSum b;
        {
          nb::gil_scoped_release release;
          std::vector<ContactPair> pairs;
          self_contact_candidates(M, X.data(), X.data(), dhat, pairs);
          b = self_contact_barrier(pairs, X.data(), dhat, kappa, &g, &H, &free_id);
        }
        std::vector<int32_t> rows, cols;
        std::vector<double> vals;
        for (const auto &t : H) { rows.push_back(t.row()); cols.push_back(t.col()); vals.push_back(t.value()); }
        return nb::make_tuple(b.energy, numpy_copy(g, {n, 3}), numpy_copy(rows, {rows.size()}),
                              numpy_copy(cols, {cols.size()}), numpy_copy(vals, {vals.size()}), b.active);
      },
      nb::arg("x"), nb::arg("faces"), nb::arg("fixed"), nb::arg("dhat"), nb::arg("kappa"),
      "The self-contact barrier Π_sc = Σ b(d), b(d) = -κ (d-d̂)² ln(d/d̂), over the non-incident\n"
      "point-triangle and edge-edge pairs of the sheet x (n,3) mm, faces (m,3), fixed (n,) bool\n"
      "(or empty); d̂ mm, κ N/mm. Returns (energy N mm (inf if some d <= 0), gradient (n,3) N,\n"
      "Hessian triplets rows, cols, values over 3*vertex + axis (Gauss-Newton, PSD; free vertices\n"
      "only), active pairs).");
  m.def(
      "self_contact_min_distance",
      [](nb::handle x_, nb::handle f_, double radius) {
        const auto X = array_arg<double>(x_, "x", {-1, 3});
        const auto F = array_arg<int32_t>(f_, "faces", {-1, 3});
        SelfContactMesh M = mesh_of(X.shape(0), F, Flags());
        int count = 0;
        double d;
        {
          nb::gil_scoped_release release;
          d = self_contact_min_distance(M, X.data(), radius, &count);
        }
        return nb::make_tuple(d, count);
      },
      nb::arg("x"), nb::arg("faces"), nb::arg("radius"),
      "Smallest distance (mm) between non-incident primitives (point-triangle, edge-edge) of the\n"
      "sheet x (n,3), faces (m,3) among the pairs closer than radius mm (inf: none), and how many\n"
      "pairs are closer than radius. 0 means the sheet touches or passes through itself.");
  m.def(
      "self_contact_motion_bound",
      [](nb::handle xa_, nb::handle xb_, nb::handle f_, Flags fixed, double dhat) {
        const auto Xa = array_arg<double>(xa_, "xa", {-1, 3});
        const auto Xb = array_arg<double>(xb_, "xb", {-1, 3});
        const auto F = array_arg<int32_t>(f_, "faces", {-1, 3});
        const size_t n = Xa.shape(0);
        if (Xb.shape(0) != n) throw std::invalid_argument("self_contact_motion_bound: xa and xb must both be (n,3)");
        SelfContactMesh M = mesh_of(n, F, fixed);
        std::vector<char> blocked;
        double t;
        {
          nb::gil_scoped_release release;
          t = self_contact_motion_bound(M, Xa.data(), Xb.data(), dhat, &blocked);
        }
        bool *out = new bool[std::max<size_t>(n, 1)];
        for (size_t i = 0; i < n; ++i) out[i] = blocked[i] != 0;
        return nb::make_tuple(t, nb::ndarray<nb::numpy, bool>(out, {n}, owner_of(out)));
      },
      nb::arg("xa"), nb::arg("xb"), nb::arg("faces"), nb::arg("fixed"), nb::arg("dhat"),
      "A move xa -> xb (n,3) mm of the sheet made outside Newton, checked by additive CCD: returns\n"
      "(t, blocked): t in [0, 1] the fraction of the linear move that keeps every non-incident pair\n"
      "apart (1: safe), blocked (n,) bool the moving vertices of the pairs that would come closer\n"
      "than half of min(start distance, dhat). fixed (n,) bool or empty: pairs of fixed vertices only\n"
      "are skipped.");
}
