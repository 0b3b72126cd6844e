// The tick: the workspace layout's slots (the same numbers as qpik/ik/qp/workspace.py's
// L_*; checked at import by qpik.ik.qp.kernels), the outcome of a native step, the stages
// the optional timer splits a step into, and the one call that builds a tick's QP in the
// workspace.
#pragma once

#include <nanobind/nanobind.h>

#include <chrono>
#include <cstdint>

namespace qpik {

enum Slot : int {
  L_NV, L_K, L_NB, L_NF, L_W, L_R, L_UP, L_LO, L_E, L_PE, L_H, L_C, L_DADD, L_CADD, L_COEF,
  L_MASK, L_D2P, L_HI, L_LOW, L_PGAIN, L_VMAX, L_TGT, L_COST, L_GL, L_JAC, L_G, L_MODE, L_IDS,
  L_QADR, L_FB, L_NFREE, L_NCOM, L_COMROW, L_CE, L_CIN, L_CPOST, L_SRD, L_SIZE,
};

enum PostureMode : int64_t { POSTURE_NONE = 0, POSTURE_PLAIN = 1, POSTURE_GIVEN = 2 };

// What a native step (Tick.step) or a native priority run (Levels.run) did; bound as
// qpik._native.Outcome (an IntEnum: it compares equal to these ints). On every code but
// kCommitted the configuration is untouched and the workspace holds the assembled QP.
enum class Outcome : int {
  kCommitted = 0,     // Tick: q integrated, kinematics updated, v in `out`. Levels: every
                      // level solved (q integrated only with dt > 0, see `committed`)
  kNotFinite = 1,     // the QP is not finite or a joint is outside its range: not solved
  kNotSolved = 2,     // the solver did not solve it (its status in the result)
  kCheckFailed = 3,   // the solution failed the check (bounds, rows or equalities)
  kNonFiniteStep = 4, // the integrated configuration was not finite (the old q restored)
};

// The stages of Tick.step the stage timer measures (Tick.timing, Tick.stage_times).
enum Stage : int {
  S_JACOBIANS,   // the frames' and the CoM's Jacobians (mj_jac*)
  S_ROWS,        // the task rows (frames, CoM, posture) and the constraints' rows
  S_GRAM,        // H = W'W + diagonal terms, c = W'r (+ terms)
  S_BOUNDS,      // the velocity box, floating-base rows, acceleration box
  S_SOLVE,       // DenseQP
  S_CHECK,       // the solution's check (bounds, rows, equalities)
  S_INTEGRATE,   // mj_integratePos and the finiteness check
  S_KINEMATICS,  // the next tick's kinematics (mj_kinematics, mj_comPos)
  S_COUNT,
};

// The timer a step runs with when timing is off: every call compiles to nothing.
struct NoTimer {
  NoTimer() = default;
  NoTimer(double*, int64_t*) {}
  void start() {}
  void lap(Stage) {}
};

// Accumulates the time since the last lap into acc[stage] [s] and counts the laps.
struct StageTimer {
  using Clock = std::chrono::steady_clock;
  double* acc;
  int64_t* count;
  Clock::time_point t{};
  void start() { t = Clock::now(); }
  void lap(Stage s) {
    const Clock::time_point now = Clock::now();
    acc[s] += std::chrono::duration<double>(now - t).count();
    ++count[s];
    t = now;
  }
};

// qpik.ik.qp.kernels.assemble on a layout already validated by the binding. `jb` is
// (6, nv) scratch. Writes (mu, |c|^2, position margin). Timer: NoTimer or StageTimer
// (laps S_ROWS, S_GRAM, S_BOUNDS).
template <class Timer>
void assemble_core(double* ws, const int64_t* iw, const int64_t* lay, const double* xmat,
                   const double* xpos, const double* qpos, int64_t nq, const double* q_target,
                   const double* body_xmat, const double* subtree_com, double scale,
                   double mu_extra, double post_lm, double* jb, double* mu, double* c_norm2,
                   double* margin, Timer& timer);

// qpik._native.Tick and qpik._native.Outcome (tick.cpp).
void bind_tick(nanobind::module_& m);
// The Outcome enum (bind_kernels.cpp), registered before bind_tick.
void bind_outcome(nanobind::module_& m);

// The free kernels: assemble, compiled_slots, frame_rows, the SE(3) operations, ...
// (bind_kernels.cpp).
void bind_kernels(nanobind::module_& m);

// qpik._native.CollisionKernel (collision.cpp).
void bind_collision(nanobind::module_& m);

// The fast frame-target setter (targets.cpp).
void bind_targets(nanobind::module_& m);

}  // namespace qpik
