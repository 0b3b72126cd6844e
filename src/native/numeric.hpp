// The native code's shared arithmetic: one dot product and one finiteness test, used by the
// QP solver (qp.cpp), the priority levels (hierarchy.cpp) and the tick (tick.cpp).
#pragma once

#include <cstddef>
#include <limits>

namespace qpik::num {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// A contiguous dot product with four partial sums (independent add chains, so the loop
// pipelines; the rounding differs from a left-to-right sum by a few ulps and is
// deterministic for a given n). The one dot product of the native code.
inline double dot(const double* a, const double* b, std::size_t n) {
  double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
  std::size_t i = 0;
  for (; i + 4 <= n; i += 4) {
    s0 += a[i] * b[i];
    s1 += a[i + 1] * b[i + 1];
    s2 += a[i + 2] * b[i + 2];
    s3 += a[i + 3] * b[i + 3];
  }
  for (; i < n; ++i) s0 += a[i] * b[i];
  return (s0 + s1) + (s2 + s3);
}
inline double dot(const double* a, const double* b, int n) {
  return dot(a, b, static_cast<std::size_t>(n > 0 ? n : 0));
}

// Every entry finite. v * 0 is 0 for every finite v and NaN for inf or NaN: four
// independent sums, no branch.
inline bool finite_all(const double* v, std::size_t len) {
  double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
  std::size_t i = 0;
  for (; i + 4 <= len; i += 4) {
    s0 += v[i] * 0.0;
    s1 += v[i + 1] * 0.0;
    s2 += v[i + 2] * 0.0;
    s3 += v[i + 3] * 0.0;
  }
  for (; i < len; ++i) s0 += v[i] * 0.0;
  const double s = (s0 + s1) + (s2 + s3);
  return s == s;
}

// A configuration the tick may commit: |q|^2 finite, the rule of the Python path
// (qpik's controller: math.isfinite(q.dot(q))), so both paths reject the same q.
inline bool norm2_finite(const double* q, std::size_t n) { return dot(q, q, n) < kInf; }

}  // namespace qpik::num
