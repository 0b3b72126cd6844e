// mink.CollisionAvoidanceLimit's rows (qpik/ik/qp/collision_rows.py, CollisionRows) in one call:
// per geom pair mink's pre-filter and qpik's bounding-sphere test, then mj_geomDistance,
// the witness-point normal and n^T (J_p2 - J_p1), through MuJoCo's C API, the same
// functions in the same order as the Python version they replace (so the same numbers).
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "args.hpp"
#include "mj.hpp"
#include "numeric.hpp"

namespace nb = nanobind;
using namespace nb::literals;

namespace qpik {

namespace {

using args::Arr;
using args::CArr;
using args::CIdx;
using args::expect;

using args::bad;
using num::kInf;

class CollisionKernel {
 public:
  CollisionKernel(nb::handle model, nb::handle data, CIdx g1, CIdx g2, CArr sphere, double gain,
                  double min_dist, double distmax, double relaxation, bool prefilter) {
    nb::module_ mujoco = nb::module_::import_("mujoco");
    if (!nb::isinstance(model, mujoco.attr("MjModel")))
      throw nb::type_error("model must be a mujoco.MjModel");
    if (!nb::isinstance(data, mujoco.attr("MjData")))
      throw nb::type_error("data must be a mujoco.MjData");
    m_ = reinterpret_cast<const mjModel*>(nb::cast<uintptr_t>(model.attr("_address")));
    d_ = reinterpret_cast<mjData*>(nb::cast<uintptr_t>(data.attr("_address")));
    if (nb::len(nb::object(data.attr("qpos"))) != static_cast<size_t>(m_->nq) ||
        nb::len(nb::object(data.attr("qvel"))) != static_cast<size_t>(m_->nv))
      bad("data was not made for model");
    const int64_t n = static_cast<int64_t>(g1.shape(0));
    expect(g2, "g2", {n});
    expect(sphere, "sphere", {n});
    for (int64_t i = 0; i < n; ++i)
      if (g1.data()[i] < 0 || g1.data()[i] >= m_->ngeom || g2.data()[i] < 0 ||
          g2.data()[i] >= m_->ngeom)
        bad("geom id of pair " + std::to_string(i) + " out of range [0, " +
            std::to_string(m_->ngeom) + ")");
    if (!(std::isfinite(gain) && std::isfinite(min_dist) && std::isfinite(distmax) &&
          std::isfinite(relaxation)))
      bad("the limit's parameters must be finite");
    pairs_.resize(static_cast<size_t>(n));
    for (int64_t i = 0; i < n; ++i) {
      Pair& p = pairs_[static_cast<size_t>(i)];
      p.g1 = static_cast<int>(g1.data()[i]);
      p.g2 = static_cast<int>(g2.data()[i]);
      p.b1 = m_->geom_bodyid[p.g1];
      p.b2 = m_->geom_bodyid[p.g2];
      p.sphere = sphere.data()[i];
      // mink's pre-filter (mj_filterSphere with the detection distance as margin).
      const double r1 = m_->geom_rbound[p.g1], r2 = m_->geom_rbound[p.g2];
      const bool plane1 = m_->geom_type[p.g1] == mjGEOM_PLANE;
      const bool plane2 = m_->geom_type[p.g2] == mjGEOM_PLANE;
      p.filter = NONE;
      if (prefilter) {
        if (r1 > 0.0 && r2 > 0.0) {
          p.filter = SPHERES;
          p.bound = r1 + r2 + distmax;
          p.bound = p.bound * p.bound;
        } else if ((plane1 && r2 > 0.0) || (plane2 && r1 > 0.0)) {
          p.filter = PLANE;
          p.plane = plane1 ? p.g1 : p.g2;
          p.other = plane1 ? p.g2 : p.g1;
          p.bound = distmax + m_->geom_rbound[p.other];
        }
      }
    }
    gain_ = gain;
    min_dist_ = min_dist;
    distmax_ = distmax;
    relaxation_ = relaxation;
    const size_t nv = static_cast<size_t>(m_->nv);
    jac1_.assign(3 * nv, 0.0);
    jac2_.assign(3 * nv, 0.0);
    model_ = nb::borrow(model);
    data_ = nb::borrow(data);
  }

  // The rows (times `scale`) into G (pairs, nv) and h (pairs,); returns whether every
  // entry written is finite (h's inf of an inactive pair aside) and the active count.
  nb::tuple fill(Arr G, Arr h, double dt, double scale) {
    const int64_t n = static_cast<int64_t>(pairs_.size());
    const int64_t nv = m_->nv;
    expect(G, "G", {n, nv});
    expect(h, "h", {n});
    const auto& api = mj();
    double* Gd = G.data();
    double* hd = h.data();
    const double gain_dt = gain_ / dt;
    double check = 0.0;
    int active = 0;
    {
      nb::gil_scoped_release nogil;
      std::fill(Gd, Gd + n * nv, 0.0);
      std::fill(hd, hd + n, kInf);
      const double* xpos = d_->geom_xpos;
      const double* xmat = d_->geom_xmat;
      double fromto[6], nrm[3];
      for (int64_t i = 0; i < n; ++i) {
        const Pair& p = pairs_[static_cast<size_t>(i)];
        if (p.filter == SPHERES) {
          const double* a = xpos + 3 * p.g1;
          const double* b = xpos + 3 * p.g2;
          const double d0 = a[0] - b[0], d1 = a[1] - b[1], d2 = a[2] - b[2];
          if (!(d0 * d0 + d1 * d1 + d2 * d2 <= p.bound)) continue;
        } else if (p.filter == PLANE) {
          const double* R = xmat + 9 * p.plane;
          const double* o = xpos + 3 * p.other;
          const double* c = xpos + 3 * p.plane;
          const double s = R[2] * (o[0] - c[0]) + R[5] * (o[1] - c[1]) + R[8] * (o[2] - c[2]);
          if (!(s <= p.bound)) continue;
        }
        // The pair's bounding spheres farther apart than the detection distance:
        // mj_geomDistance would return distmax.
        if (p.sphere > 0.0 && api.dist3(xpos + 3 * p.g1, xpos + 3 * p.g2) > p.sphere) continue;
        const double d = api.geom_distance(m_, d_, p.g1, p.g2, distmax_, fromto);
        if (std::fabs(d - distmax_) < 1e-12) continue;
        api.sub3(nrm, fromto + 3, fromto);
        api.normalize3(nrm);
        api.jac(m_, d_, jac2_.data(), nullptr, fromto + 3, p.b2);
        api.jac(m_, d_, jac1_.data(), nullptr, fromto, p.b1);
        api.sub_from(jac2_.data(), jac1_.data(), static_cast<int>(3 * nv));
        double* row = Gd + i * nv;
        api.mul_mat_t_vec(row, jac2_.data(), nrm, 3, static_cast<int>(nv));
        if (d >= 0.0) api.scl(row, row, -1.0, static_cast<int>(nv));
        const double bound =
            d > min_dist_ ? gain_dt * (d - min_dist_) + relaxation_ : relaxation_;
        hd[i] = bound * scale;
        for (int64_t k = 0; k < nv; ++k) check += row[k] * 0.0;
        check += hd[i] * 0.0;
        ++active;
      }
    }
    return nb::make_tuple(check == check, active);
  }

 private:
  enum Filter { NONE, SPHERES, PLANE };
  struct Pair {
    int g1, g2, b1, b2;
    double sphere;
    Filter filter;
    int plane = -1, other = -1;
    double bound = 0.0;
  };
  const mjModel* m_ = nullptr;
  mjData* d_ = nullptr;
  std::vector<Pair> pairs_;
  double gain_ = 0.0, min_dist_ = 0.0, distmax_ = 0.0, relaxation_ = 0.0;
  std::vector<double> jac1_, jac2_;
  nb::object model_, data_;
};

}  // namespace

void bind_collision(nb::module_& m) {
  nb::class_<CollisionKernel>(m, "CollisionKernel")
      .def(nb::init<nb::handle, nb::handle, CIdx, CIdx, CArr, double, double, double, double,
                    bool>(),
           "model"_a, "data"_a, "g1"_a.noconvert(), "g2"_a.noconvert(), "sphere"_a.noconvert(),
           "gain"_a, "min_dist"_a, "distmax"_a, "relaxation"_a, "prefilter"_a,
           "mink.CollisionAvoidanceLimit's rows for the geom pairs (g1[i], g2[i]) on this "
           "model and data: sphere[i] is the pair's bounding-sphere reach (0: no per-pair "
           "test), prefilter mink's broadphase.")
      .def("fill", &CollisionKernel::fill, "G"_a.noconvert(), "h"_a.noconvert(), "dt"_a,
           "scale"_a,
           "The rows into G (pairs, nv) and h (pairs,) (h times scale); returns (every "
           "written entry finite, active pairs).");
}

}  // namespace qpik
