// SE(3) arithmetic of mink's frame task, ported from the numba kernels
// (src/qpik/ik/qp/kernels.py), which follow mink.lie._lie_ops_c step by step in the same
// order of operations. Quaternions (w, x, y, z), poses wxyz_xyz (7), tangents [v; omega]
// (6), matrices row-major. Compiled with -ffp-contract=off so that no multiply-add is fused.
#pragma once

#include <cmath>

namespace qpik::se3 {

constexpr double kEps = 1e-10;

using M3 = double[3][3];

inline void quat_rotate(double w, double x, double y, double z, double v0, double v1, double v2,
                        double out[3]) {
  const double tx = 2.0 * (y * v2 - z * v1);
  const double ty = 2.0 * (z * v0 - x * v2);
  const double tz = 2.0 * (x * v1 - y * v0);
  out[0] = v0 + w * tx + (y * tz - z * ty);
  out[1] = v1 + w * ty + (z * tx - x * tz);
  out[2] = v2 + w * tz + (x * ty - y * tx);
}

// Unit quaternion of a row-major rotation matrix (9) (Shepperd's method).
inline void mat_to_quat(const double* R, double q[4]) {
  const double tr = R[0] + R[4] + R[8];
  double w, x, y, z;
  if (tr > 0.0) {
    const double s = std::sqrt(tr + 1.0) * 2.0;
    w = 0.25 * s; x = (R[7] - R[5]) / s; y = (R[2] - R[6]) / s; z = (R[3] - R[1]) / s;
  } else if (R[0] > R[4] && R[0] > R[8]) {
    const double s = std::sqrt(1.0 + R[0] - R[4] - R[8]) * 2.0;
    w = (R[7] - R[5]) / s; x = 0.25 * s; y = (R[1] + R[3]) / s; z = (R[2] + R[6]) / s;
  } else if (R[4] > R[8]) {
    const double s = std::sqrt(1.0 + R[4] - R[0] - R[8]) * 2.0;
    w = (R[2] - R[6]) / s; x = (R[1] + R[3]) / s; y = 0.25 * s; z = (R[5] + R[7]) / s;
  } else {
    const double s = std::sqrt(1.0 + R[8] - R[0] - R[4]) * 2.0;
    w = (R[3] - R[1]) / s; x = (R[2] + R[6]) / s; y = (R[5] + R[7]) / s; z = 0.25 * s;
  }
  const double n = std::sqrt(w * w + x * x + y * y + z * z);
  if (n > 0.0) {
    const double inv = 1.0 / n;
    w = w * inv; x = x * inv; y = y * inv; z = z * inv;
  }
  q[0] = w; q[1] = x; q[2] = y; q[3] = z;
}

// out = a^-1 b for poses wxyz_xyz (7).
inline void inverse_multiply(const double* a, const double* b, double* out) {
  const double w = a[0], x = -a[1], y = -a[2], z = -a[3];
  double it[3];
  quat_rotate(w, x, y, z, -a[4], -a[5], -a[6], it);
  const double bw = b[0], bx = b[1], by = b[2], bz = b[3];
  out[0] = w * bw - x * bx - y * by - z * bz;
  out[1] = w * bx + x * bw + y * bz - z * by;
  out[2] = w * by - x * bz + y * bw + z * bx;
  out[3] = w * bz + x * by - y * bx + z * bw;
  double r[3];
  quat_rotate(w, x, y, z, b[4], b[5], b[6], r);
  out[4] = r[0] + it[0];
  out[5] = r[1] + it[1];
  out[6] = r[2] + it[2];
}

inline void skew(double v0, double v1, double v2, M3 out) {
  out[0][0] = 0.0; out[0][1] = -v2; out[0][2] = v1;
  out[1][0] = v2; out[1][1] = 0.0; out[1][2] = -v0;
  out[2][0] = -v1; out[2][1] = v0; out[2][2] = 0.0;
}

inline void mm3(const M3 A, const M3 B, M3 out) {
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      out[i][j] = A[i][0] * B[0][j] + A[i][1] * B[1][j] + A[i][2] * B[2][j];
}

// SE(3) logarithm of T (7) into out (6).
inline void log(const double* T, double* out) {
  double w = T[0], x = T[1], y = T[2], z = T[3];
  if (w < 0.0) { w = -w; x = -x; y = -y; z = -z; }
  const double norm = std::sqrt(x * x + y * y + z * z);
  double o0, o1, o2;
  if (norm < kEps) {
    o0 = o1 = o2 = 0.0;
  } else {
    const double inv = 1.0 / norm;
    const double angle = 2.0 * std::atan2(norm, w);
    o0 = angle * (x * inv); o1 = angle * (y * inv); o2 = angle * (z * inv);
  }
  const double theta = std::sqrt(o0 * o0 + o1 * o1 + o2 * o2);
  const double t2 = theta * theta;
  M3 skw, skw2, vinv;
  skew(o0, o1, o2, skw);
  mm3(skw, skw, skw2);
  if (t2 < kEps) {
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) vinv[i][j] = -0.5 * skw[i][j] + skw2[i][j] / 12.0;
  } else {
    const double half = 0.5 * theta;
    const double coeff = (1.0 - 0.5 * theta * std::cos(half) / std::sin(half)) / t2;
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) vinv[i][j] = -0.5 * skw[i][j] + coeff * skw2[i][j];
  }
  for (int i = 0; i < 3; ++i) vinv[i][i] += 1.0;
  const double p0 = T[4], p1 = T[5], p2 = T[6];
  for (int i = 0; i < 3; ++i) out[i] = vinv[i][0] * p0 + vinv[i][1] * p1 + vinv[i][2] * p2;
  out[3] = o0; out[4] = o1; out[5] = o2;
}

// SO(3) left-Jacobian inverse (3, 3) of the rotation vector (o0, o1, o2).
inline void ljacinv(double o0, double o1, double o2, M3 out) {
  const double theta = std::sqrt(o0 * o0 + o1 * o1 + o2 * o2);
  const double t2 = theta * theta;
  double beta;
  if (theta < kEps) {
    beta = (1.0 / 12.0) * (1.0 + t2 / 60.0 * (1.0 + t2 / 42.0 * (1.0 + t2 / 40.0)));
  } else {
    beta = (1.0 / t2) * (1.0 - (theta * std::sin(theta) / (2.0 * (1.0 - std::cos(theta)))));
  }
  const double inner = o0 * o0 + o1 * o1 + o2 * o2;
  const double o[3] = {o0, o1, o2};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) out[i][j] = beta * (o[i] * o[j] - (i == j ? inner : 0.0));
  const double a0 = -0.5 * o0, a1 = -0.5 * o1, a2 = -0.5 * o2;
  out[0][1] += -a2;
  out[0][2] += a1;
  out[1][0] += a2;
  out[1][2] += -a0;
  out[2][0] += -a1;
  out[2][1] += a0;
  for (int i = 0; i < 3; ++i) out[i][i] += 1.0;
}

// The Q block (3, 3) of the SE(3) Jacobian of the tangent c (6).
inline void q_matrix(const double* c, M3 out) {
  const double w0 = c[3], w1 = c[4], w2 = c[5];
  const double theta = std::sqrt(w0 * w0 + w1 * w1 + w2 * w2);
  const double t2 = theta * theta;
  const double A = 0.5;
  double B, C, D;
  if (t2 < kEps) {
    B = (1.0 / 6.0) + (1.0 / 120.0) * t2;
    C = -(1.0 / 24.0) + (1.0 / 720.0) * t2;
    D = -(1.0 / 60.0);
  } else {
    const double t4 = t2 * t2;
    const double st = std::sin(theta);
    const double ct = std::cos(theta);
    B = (theta - st) / (t2 * theta);
    C = (1.0 - 0.5 * t2 - ct) / t4;
    D = (2.0 * theta - 3.0 * st + theta * ct) / (2.0 * t4 * theta);
  }
  M3 V, W, VW, WV, WVW, VWW, WVWW, WWVW;
  skew(c[0], c[1], c[2], V);
  skew(w0, w1, w2, W);
  mm3(V, W, VW);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) WV[i][j] = VW[j][i];  // (VW)' = WV for skew matrices
  mm3(WV, W, WVW);
  mm3(VW, W, VWW);
  mm3(WVW, W, WVWW);
  mm3(W, WVW, WWVW);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      out[i][j] = A * V[i][j] + B * (WV[i][j] + VW[i][j] + WVW[i][j]) -
                  C * (VWW[i][j] - VWW[j][i] - 3.0 * WVW[i][j]) +
                  D * (WVWW[i][j] + WWVW[i][j]);
}

// Right-Jacobian inverse (6, 6), row-major, of the SE(3) logarithm at T (7).
inline void jlog(const double* T, double* out) {
  double neg[6];
  log(T, neg);
  for (int i = 0; i < 6; ++i) neg[i] = -neg[i];
  for (int i = 0; i < 36; ++i) out[i] = 0.0;
  if (neg[3] * neg[3] + neg[4] * neg[4] + neg[5] * neg[5] < kEps) {
    for (int i = 0; i < 6; ++i) out[i * 6 + i] = 1.0;
    return;
  }
  M3 Q, lji, QJ, JQJ;
  q_matrix(neg, Q);
  ljacinv(neg[3], neg[4], neg[5], lji);
  mm3(Q, lji, QJ);
  mm3(lji, QJ, JQJ);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      out[i * 6 + j] = lji[i][j];
      out[(i + 3) * 6 + j + 3] = lji[i][j];
      out[i * 6 + j + 3] = -JQJ[i][j];
    }
}

}  // namespace qpik::se3
