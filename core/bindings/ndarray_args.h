// Array arguments of the bindings (core/bindings/*.cpp).
//
// nanobind's ndarray caster converts dtype and memory order of plain numpy
// arrays, but rejects lists and ndarray subclasses that need a conversion
// (trimesh's TrackedArray with int64 faces, say). Going once through
// numpy.ascontiguousarray accepts every array-like, and the shape check gives
// a ValueError that names the argument instead of an overload listing.
#pragma once
#include <cstdint>
#include <initializer_list>
#include <stdexcept>
#include <string>
#include <type_traits>

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

namespace fabsim_args {

namespace nb = nanobind;

inline std::string dtype_name(nb::handle a) {
  nb::object s = nb::steal(PyObject_Str(a.attr("dtype").ptr()));
  const char *c = s.is_valid() ? PyUnicode_AsUTF8(s.ptr()) : nullptr;
  if (!c) PyErr_Clear();
  return c ? c : "?";
}

inline bool is_integer(nb::handle np, nb::handle a) {
  return PyObject_IsTrue(np.attr("issubdtype")(a.attr("dtype"), np.attr("integer")).ptr()) == 1;
}

template <typename Scalar>
using CArray = nb::ndarray<const Scalar, nb::c_contig, nb::device::cpu>;

// shape: expected extents, -1 for any. Integer arguments must hold integers
// (no silent truncation of float index arrays).
template <typename Scalar>
CArray<Scalar> array_arg(nb::handle obj, const char *name, std::initializer_list<int64_t> shape) {
  static_assert(std::is_same_v<Scalar, double> || std::is_same_v<Scalar, int32_t>);
  const char *dtype = std::is_same_v<Scalar, double> ? "float64" : "int32";
  auto shape_text = [&]() {
    std::string s = "(";
    bool first = true;
    for (int64_t e : shape) {
      if (!first) s += ",";
      s += e < 0 ? std::string("*") : std::to_string(e);
      first = false;
    }
    return s + (shape.size() == 1 ? ",)" : ")");
  };
  CArray<Scalar> out;
  if (!nb::try_cast(obj, out, /*convert=*/false)) {
    nb::module_ np = nb::module_::import_("numpy");
    nb::object a = np.attr("asarray")(obj);
    if (std::is_same_v<Scalar, int32_t> && !is_integer(np, a))
      throw std::invalid_argument(std::string(name) + ": expected an integer array, got dtype " +
                                  dtype_name(a));
    a = np.attr("ascontiguousarray")(a, nb::arg("dtype") = dtype);
    if (!nb::try_cast(a, out, false))
      throw std::invalid_argument(std::string(name) + ": cannot read as a " + dtype + " array");
  }
  bool ok = out.ndim() == shape.size();
  size_t i = 0;
  for (int64_t e : shape) {
    if (ok && e >= 0 && (int64_t)out.shape(i) != e) ok = false;
    ++i;
  }
  if (!ok) {
    std::string got = "(";
    for (size_t a = 0; a < out.ndim(); ++a) {
      if (a) got += ",";
      got += std::to_string(out.shape(a));
    }
    throw std::invalid_argument(std::string(name) + ": expected shape " + shape_text() + " " + dtype +
                                ", got " + got + (out.ndim() == 1 ? ",)" : ")"));
  }
  return out;
}

// Arrays of any number of dimensions (checked by the caller).
template <typename Scalar>
CArray<Scalar> array_arg_any(nb::handle obj, const char *name) {
  CArray<Scalar> out;
  if (nb::try_cast(obj, out, false)) return out;
  nb::module_ np = nb::module_::import_("numpy");
  nb::object a = np.attr("asarray")(obj);
  if (std::is_same_v<Scalar, int32_t> && !is_integer(np, a))
    throw std::invalid_argument(std::string(name) + ": expected an integer array");
  a = np.attr("ascontiguousarray")(a, nb::arg("dtype") = std::is_same_v<Scalar, double> ? "float64" : "int32");
  if (!nb::try_cast(a, out, false)) throw std::invalid_argument(std::string(name) + ": cannot read as an array");
  return out;
}

// A capsule that frees a new[]-allocated buffer: hands it to an ndarray
// returned to Python.
template <class T>
nb::capsule owner_of(T *p) {
  return nb::capsule(p, [](void *q) noexcept { delete[] static_cast<T *>(q); });
}

}  // namespace fabsim_args
