// The batch's native side (batch.cpp): a pool of threads that runs many members' work
// without the GIL, and the two halves of Tick.run a batch of controllers calls per member
// (implemented by tick.cpp's Tick, so a member's tick is the one Tick.run runs).
#pragma once

#include <Python.h>
#include <nanobind/nanobind.h>

#include <cstdint>
#include <functional>

#include "tick.hpp"

namespace qpik {

// Releases the GIL for its scope when this thread holds it (the pool's threads never do):
// the tick's core runs the same whether the caller is Python's thread or the pool's.
struct ReleaseIfHeld {
  PyThreadState* state = PyGILState_Check() ? PyEval_SaveThread() : nullptr;
  ReleaseIfHeld() = default;
  ReleaseIfHeld(const ReleaseIfHeld&) = delete;
  ReleaseIfHeld& operator=(const ReleaseIfHeld&) = delete;
  ~ReleaseIfHeld() {
    if (state != nullptr) PyEval_RestoreThread(state);
  }
};

// What Tick.run returns, as numbers (its tuple's fields in order).
struct RunOut {
  Outcome code = Outcome::kNotFinite;
  int iterations = 0;
  double solve_time = 0.0, norm2 = 0.0, r2 = 0.0;
  int active = 0;
  double mu = 0.0, c_norm2 = 0.0, margin = 0.0;
  int relaxed = -1;
};

// Tick.run in two halves: read() with the GIL (the tasks' inputs into the workspace; false
// where run() returns -1), then compute() without it (the whole tick, the record written
// into `rec`, nv + nq + telemetry doubles, when it commits). One member's halves in order.
class TickRun {
 public:
  virtual ~TickRun() = default;
  virtual int64_t record_width() const = 0;
  virtual bool run_read(double dt, double* rec) = 0;
  virtual void run_compute(double dt, double damping, double tol2, double bound_tol,
                           RunOut& out) = 0;
};

// The TickRun of a qpik._native.Tick (tick.cpp); a TypeError for anything else.
TickRun& tick_run(nanobind::handle tick);

// Runs job(slot) on `workers` threads at once: slot 0 on the caller's (with the GIL as the
// caller holds it), slots 1.. on the pool's (started on first use, kept for later calls,
// never holding the GIL); returns when every job returned. An exception from any job is
// rethrown here (the first), after all returned.
void pool_run(int workers, const std::function<void(int)>& job);

// The threads of the machine (std::thread::hardware_concurrency, at least 1).
int hardware_threads();

// qpik._native.run_ticks and qpik._native.pool_threads (batch.cpp).
void bind_batch(nanobind::module_& m);

}  // namespace qpik
