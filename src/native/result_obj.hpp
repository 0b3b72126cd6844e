// The fast tick's result (qpik.ik.control.result.CommittedResult) built in native code:
// the object allocated as object.__new__ allocates it and its slots written through the
// offsets of their member descriptors (looked up once), the assembly's scalars set on
// the Python Assembler. Used by Tick.run (tick.cpp) when bound with Tick.set_result.
#pragma once

#include <nanobind/nanobind.h>

#include <cstdint>
#include <string>

#include "args.hpp"

namespace qpik {

class ResultMaker {
 public:
  // cls: CommittedResult; ctx: the shared tuple of its results; ok: Status.OK; qp: the
  // Assembler; clock: time.perf_counter; stuck_v2, stuck_e2: the stall test's bounds.
  void bind(nanobind::handle cls, nanobind::handle ctx, nanobind::handle ok,
            nanobind::handle qp, nanobind::handle clock, double stuck_v2, double stuck_e2);
  bool ready() const { return cls_.is_valid(); }
  // The ledger's stall test on |v|^2 and |r|^2 dt^2 (the result is then Python's).
  bool may_stall(double v2, double r2dt2) const { return v2 < stuck_v2_ && r2dt2 > stuck_e2_; }
  // The result of a committed tick begun at t_start (the clock's) over records[row]; a new
  // reference, or nullptr with the Python error set.
  PyObject* make(double dt, double t_start, double solve_time, long iterations,
                 PyObject* records, int64_t row, long active, double mu, double c_norm2,
                 double margin) const;

 private:
  enum Slot { kStatus, kDt, kSolve, kTick, kIters, kRec, kRow, kActive, kCtx, kOverrun, kN };
  nanobind::object cls_, ctx_, ok_, qp_, clock_;  // qp_: a weak reference
  nanobind::object names_[3];  // c_norm2, regularization, position_margin
  Py_ssize_t off_[kN] = {};
  double stuck_v2_ = 0.0, stuck_e2_ = 0.0;
  bool perf_counter_ = false;  // clock_ is time.perf_counter
};

// The fast tick's record block (n, width): the one given last is kept alive here (a
// result's view of its row stays valid); the same object again, or None, costs a compare.
class RecordBlock {
 public:
  args::Arr& take(nanobind::handle block_in, int64_t width) {
    if (block_in.ptr() == handle_.ptr()) return block_;
    if (!block_in.is_none()) {
      args::Arr block;
      if (!nanobind::try_cast<args::Arr>(block_in, block, false))  // float64, C-contiguous
        throw nanobind::type_error("records must be a C-contiguous float64 array");
      if (block.ndim() != 2 || static_cast<int64_t>(block.shape(1)) != width)
        args::bad("records must be (n, " + std::to_string(width) + ")");
      block_ = block;
      handle_ = nanobind::borrow(block_in);
    } else if (!handle_.is_valid()) {
      args::bad("records None before a block was given");
    }
    return block_;
  }
  PyObject* ptr() const { return handle_.ptr(); }

 private:
  args::Arr block_;
  nanobind::object handle_;
};

}  // namespace qpik
