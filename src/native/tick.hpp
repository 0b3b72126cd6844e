// The tick's assembly: the workspace layout's slots (the same numbers as
// qpik/ik/qp/workspace.py's L_*; checked at import by qpik.ik.qp.kernels) and the one call
// that builds a tick's QP in the workspace.
#pragma once

#include <nanobind/nanobind.h>

#include <cstdint>

namespace qpik {

enum Slot : int {
  L_NV, L_K, L_NB, L_NF, L_W, L_R, L_UP, L_LO, L_E, L_PE, L_H, L_C, L_DADD, L_CADD, L_COEF,
  L_MASK, L_D2P, L_HI, L_LOW, L_PGAIN, L_VMAX, L_TGT, L_COST, L_GL, L_JAC, L_G, L_MODE, L_IDS,
  L_QADR, L_FB, L_NFREE, L_NCOM, L_COMROW, L_CE, L_CIN, L_CPOST, L_SRD, L_SIZE,
};

enum PostureMode : int64_t { POSTURE_NONE = 0, POSTURE_PLAIN = 1, POSTURE_GIVEN = 2 };

// qpik.ik.qp.kernels.assemble on a layout already validated by the binding. `jb` is
// (6, nv) scratch. Writes (mu, |c|^2, position margin).
void assemble_core(double* ws, const int64_t* iw, const int64_t* lay, const double* xmat,
                   const double* xpos, const double* qpos, int64_t nq, const double* q_target,
                   const double* body_xmat, const double* subtree_com, double scale,
                   double mu_extra, double post_lm, double* jb, double* mu, double* c_norm2,
                   double* margin);

void bind_tick(nanobind::module_& m);

// qpik._native.CollisionKernel (collision.cpp).
void bind_collision(nanobind::module_& m);

}  // namespace qpik
