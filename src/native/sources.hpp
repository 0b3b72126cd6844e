// The fast tick's inputs (Tick.set_sources, Tick.run): the tasks whose targets, costs,
// gains and dampings the native tick reads from their Python objects each tick, written
// into the workspace exactly where Assembler._prepare writes them in Python.
#pragma once

#include <nanobind/nanobind.h>

#include <cstdint>
#include <vector>

#include <mujoco/mujoco.h>

namespace qpik {

class TaskSources {
 public:
  // The core frames' tasks (in the kernel's frame order), the CoM task and the posture
  // task (None when the tick has none), for a model of nq, nv.
  void bind(nanobind::list frames, nanobind::object com, nanobind::object posture, int nq,
            int nv);

  // With the GIL: the inputs into ws (layout lay, posture mode `mode`, a CoM task when
  // `com`): frames' target, cost, gain and LM damping; the CoM's; the posture's cost^2
  // mask and cost^2 mask gain scale, its target (q_target()) and, off hinge-and-slide
  // models, its error by mj_differentiatePos; *post_lm = lm gain^2. False (the Python
  // error cleared) when an input is not a float64 array of its size or a number, or a
  // target is unset: the caller then gathers in Python.
  bool read(double* ws, const int64_t* lay, int64_t mode, bool com, double scale,
            const mjModel* m, const mjData* d, double* post_lm);

  // The posture target read by the last read() (nq).
  const double* q_target() const { return q_tgt_.data(); }

 private:
  std::vector<nanobind::object> frames_;
  nanobind::object com_, posture_;
  std::vector<double> q_tgt_, p_cost_;
};

}  // namespace qpik
