// Argument checks shared by the bindings: shapes are checked here before any native code
// reads an array (dtype, contiguity and device are nanobind's, through the ndarray types).
#pragma once

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <cstdint>
#include <initializer_list>
#include <string>

namespace qpik::args {

namespace nb = nanobind;

using Arr = nb::ndarray<double, nb::c_contig, nb::device::cpu>;
using CArr = nb::ndarray<const double, nb::c_contig, nb::device::cpu>;
using CIdx = nb::ndarray<const int64_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;

inline std::string shape_of(const nb::ndarray<>& a) {
  std::string s = "(";
  for (size_t i = 0; i < a.ndim(); ++i) {
    s += std::to_string(a.shape(i));
    if (a.ndim() == 1 || i + 1 < a.ndim()) s += i + 1 < a.ndim() ? ", " : ",";
  }
  return s + ")";
}

// A ValueError with this message (a wrong shape, index or layout).
[[noreturn]] inline void bad(const std::string& msg) { throw nb::value_error(msg.c_str()); }

template <typename A>
inline void expect(const A& a, const char* name, std::initializer_list<int64_t> shape) {
  bool ok = a.ndim() == shape.size();
  size_t i = 0;
  for (int64_t s : shape) {
    if (!ok) break;
    ok = s < 0 || static_cast<int64_t>(a.shape(i)) == s;
    ++i;
  }
  if (!ok) {
    std::string want = "(";
    i = 0;
    for (int64_t s : shape) {
      want += s < 0 ? std::string("*") : std::to_string(s);
      want += (++i < shape.size()) ? ", " : (shape.size() == 1 ? "," : "");
    }
    want += ")";
    nb::ndarray<> any(a);
    throw nb::value_error((std::string(name) + " has shape " + shape_of(any) + ", expected " +
                           want).c_str());
  }
}

}  // namespace qpik::args
