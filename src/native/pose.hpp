// qpik.solve_pose's search in one native call (qpik/ik/solve/pose_native.py drives it).
#pragma once

#include <nanobind/nanobind.h>

namespace qpik {

// Binds qpik._native.PoseSearch.
void bind_pose(nanobind::module_& m);

}  // namespace qpik
