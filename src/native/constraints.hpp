// Kernels of the constraints the one-call tick assembles besides the tasks: the support
// polygon's rows (qpik/ik/problem/support.py), and the velocity box's bounds from the previous
// command with braking near the position limits (qpik/ik/qp/native_rows.py,
// CommandBounds.apply). Same formulas and the same order of
// operations as the Python they replace (tests compare them); arrays are checked by the
// bindings (tick.cpp) before these run.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <utility>
#include <vector>

#include "kernels.hpp"

namespace qpik::kern {

// Counter-clockwise hull of the n points xy (2 n) into out (2 h), h returned: Andrew's
// monotone chain with an exact turn test on the points sorted and deduplicated, then the
// vertices within tol of the chord of their neighbours dropped (qpik.ik.problem.support.convex_hull).
inline int convex_hull(const double* xy, int n, double tol, std::vector<std::pair<double, double>>& pts,
                       std::vector<std::pair<double, double>>& hull, double* out) {
  pts.clear();
  for (int i = 0; i < n; ++i) pts.emplace_back(xy[2 * i], xy[2 * i + 1]);
  std::sort(pts.begin(), pts.end());
  pts.erase(std::unique(pts.begin(), pts.end()), pts.end());
  const int np = static_cast<int>(pts.size());
  hull.clear();
  if (np <= 2) {
    for (int i = 0; i < np; ++i) {
      out[2 * i] = pts[i].first;
      out[2 * i + 1] = pts[i].second;
    }
    return np;
  }
  auto chain = [&](bool reverse) {
    const size_t start = hull.size();
    for (int j = 0; j < np; ++j) {
      const auto& p = pts[reverse ? np - 1 - j : j];
      while (hull.size() >= start + 2) {
        const auto& o = hull[hull.size() - 2];
        const auto& a = hull[hull.size() - 1];
        if ((a.first - o.first) * (p.second - o.second) -
                (a.second - o.second) * (p.first - o.first) > 0.0)
          break;
        hull.pop_back();
      }
      hull.push_back(p);
    }
    hull.pop_back();  // the last point starts the other chain
  };
  chain(false);
  chain(true);
  bool changed = true;
  while (changed && hull.size() > 3) {
    changed = false;
    const int h = static_cast<int>(hull.size());
    for (int i = 0; i < h; ++i) {
      const auto& p = hull[(i + h - 1) % h];
      const auto& a = hull[i];
      const auto& q = hull[(i + 1) % h];
      const double chord = std::hypot(q.first - p.first, q.second - p.second);
      if (chord == 0.0) continue;
      const double dist = std::fabs((q.first - p.first) * (a.second - p.second) -
                                    (q.second - p.second) * (a.first - p.first)) / chord;
      if (dist < tol) {
        hull.erase(hull.begin() + i);
        changed = true;
        break;
      }
    }
  }
  const int h = static_cast<int>(hull.size());
  for (int i = 0; i < h; ++i) {
    out[2 * i] = hull[i].first;
    out[2 * i + 1] = hull[i].second;
  }
  return h;
}

// The support polygon's rows in velocity units, one per edge of the hull verts (h, 2):
// G_i = n_i' Jc[:2] and h_i = gain s_i / dt (s_i = d_i - margin - n_i . com >= 0) or
// max(s_i, -return_speed dt) / dt (the CoM outside the shrunk polygon). jc is the CoM's
// (3, nv) Jacobian. Rows h..rows-1 are cleared (0 v <= inf). Returns the CoM's signed
// distance inside the polygon [m] (no margin; -inf for fewer than 3 vertices, no rows).
inline double support_rows(const double* verts, int h, const double* com, const double* jc,
                           double margin, double gain, double return_speed, double dt,
                           double* G, double* hr, int64_t rows, int64_t nv) {
  const size_t nvs = static_cast<size_t>(nv);
  double inside = kInf;
  const int used = h >= 3 ? h : 0;
  for (int i = 0; i < used; ++i) {
    const double* v0 = verts + 2 * i;
    const double* v1 = verts + 2 * ((i + 1) % h);
    double nx = v1[1] - v0[1], ny = -(v1[0] - v0[0]);
    const double norm = std::sqrt(nx * nx + ny * ny);
    nx /= norm;
    ny /= norm;
    const double d = nx * v0[0] + ny * v0[1];
    const double dist = d - (nx * com[0] + ny * com[1]);
    inside = pymin(inside, dist);
    const double slack = d - margin - (nx * com[0] + ny * com[1]);
    const double hd = slack >= 0.0 ? gain * slack : pymax(slack, -return_speed * dt);
    hr[i] = hd / dt;
    double* g = G + static_cast<size_t>(i) * nvs;
    for (size_t j = 0; j < nvs; ++j) g[j] = nx * jc[j] + ny * jc[nvs + j];
  }
  for (int64_t i = used; i < rows; ++i) {
    hr[i] = kInf;
    double* g = G + static_cast<size_t>(i) * nvs;
    for (size_t j = 0; j < nvs; ++j) g[j] = 0.0;
  }
  return used ? inside : -kInf;
}

// The velocity box intersected with the braking bound toward each position limit and
// with the acceleration box v_prev -+ a dt (a: (nv,), inf where unbounded; g: the
// position limit's gain). Where the acceleration box conflicts with the rest it gives way
// (the dof pinned at the nearest allowed velocity) and relaxed[i] is set to 1. Returns
// the number of relaxed dofs.
inline int command_bounds(const double* q, const int64_t* qadr, const double* hi,
                          const double* lo, const double* g, const double* a,
                          const double* v_prev, double dt, double give_tol, double* ub,
                          double* lb, double* relaxed, int64_t nv) {
  int count = 0;
  for (int64_t i = 0; i < nv; ++i) {
    relaxed[i] = 0.0;
    const double ai = a[i];
    if (!(ai < kInf)) continue;
    if (!(hi[i] == kInf && lo[i] == -kInf)) {  // braking toward the position limits
      const double qi = q[qadr[i]];
      const double gi = g[i];
      const double margin = pymax(1.0 - gi, 0.0) / gi * ai * dt * dt;
      double brake[2];
      const double dist[2] = {pymax(hi[i] - qi, 0.0), pymax(qi - lo[i], 0.0)};
      for (int s = 0; s < 2; ++s) {
        const double e = pymin(dist[s] * (gi / dt), ai * dt);
        double d = pymax(dist[s] - margin, 0.0);
        d = std::sqrt(d * (2.0 * ai)) - 0.5 * ai * dt;
        brake[s] = pymax(d, e);
      }
      ub[i] = pymin(ub[i], pymax(brake[0], lb[i]));
      lb[i] = pymax(lb[i], pymin(-brake[1], ub[i]));
    }
    const double step = ai * dt;
    const double alo = v_prev[i] - step, ahi = v_prev[i] + step;
    if (alo > ub[i] + give_tol || ahi < lb[i] - give_tol) {
      relaxed[i] = 1.0;
      ++count;
    }
    lb[i] = pymax(lb[i], pymin(alo, ub[i]));
    ub[i] = pymin(ub[i], pymax(ahi, lb[i]));
  }
  return count;
}

}  // namespace qpik::kern
