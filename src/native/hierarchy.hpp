// Strict priority levels in one native call (qpik/ik/control/hierarchy.py, docs/priorities.md):
// the lexicographic sequence of QPs over an assembled workspace.
#pragma once

#include <nanobind/nanobind.h>

namespace qpik {

// Binds qpik._native.Levels.
void bind_hierarchy(nanobind::module_& m);

}  // namespace qpik
