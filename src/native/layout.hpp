// The workspace layout (qpik/ik/qp/workspace.py): its validation, done by every binding
// before native code reads or writes the workspace, and the checked assembly over it.
// Shared by the Tick class (tick.cpp) and the free kernels' bindings (bind_kernels.cpp).
#pragma once

#include <nanobind/nanobind.h>

#include <cstdint>
#include <string>
#include <vector>

#include "args.hpp"

namespace qpik {

using args::bad;

// Length of a 0-d or 1-d array.
inline int64_t len(const args::CArr& a) {
  return a.ndim() == 0 ? 1 : static_cast<int64_t>(a.shape(0));
}

// Every idx[i] in [lo, hi), else a ValueError naming `name`.
void check_indices(const int64_t* idx, int64_t n, int64_t lo, int64_t hi, const char* name);

// 6 x nv scratch for frame_rows: on the stack for small nv.
struct Scratch {
  double stack[6 * 64];
  std::vector<double> heap;
  double* get(int64_t nv) {
    if (nv <= 64) return stack;
    heap.resize(6 * static_cast<size_t>(nv));
    return heap.data();
  }
};

// Validated view of the workspace's layout (see qpik/ik/qp/workspace.py).
struct Layout {
  int64_t nv, k, nb, nf, mode, nfree, ncom, comrow;
  const int64_t* lay;
};

// Every count and region of `lay` checked against ws and iw (ValueError).
Layout check_layout(const args::Arr& ws, const args::CIdx& iw, const args::CIdx& lay);

// assemble_core on a checked layout, after checking the arrays it reads (frame ids,
// qpos addresses, floating-base indices); without the GIL. Returns (mu, |c|^2, margin).
nanobind::tuple assemble_checked(const Layout& o, args::Arr& ws, const args::CIdx& iw,
                                 const args::CArr& xmat, const args::CArr& xpos,
                                 const args::CArr& qpos, const args::CArr& q_target,
                                 const args::CArr& body_xmat, const args::CArr& subtree_com,
                                 double scale, double mu_extra, double post_lm);

}  // namespace qpik
