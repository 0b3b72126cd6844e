// The MuJoCo C functions qpik._native calls, bound at import to the libmujoco that the
// `mujoco` Python package has already loaded (never a second copy of the library).
#pragma once

#include <cstdint>
#include <string>

#include <mujoco/mujoco.h>

namespace qpik {

struct MjApi {
  int (*version)(void) = nullptr;
  const char* (*version_string)(void) = nullptr;
  void (*kinematics)(const mjModel*, mjData*) = nullptr;
  void (*com_pos)(const mjModel*, mjData*) = nullptr;
  void (*jac_site)(const mjModel*, const mjData*, mjtNum*, mjtNum*, int) = nullptr;
  void (*jac_body)(const mjModel*, const mjData*, mjtNum*, mjtNum*, int) = nullptr;
  void (*jac_geom)(const mjModel*, const mjData*, mjtNum*, mjtNum*, int) = nullptr;
  void (*jac_subtree_com)(const mjModel*, mjData*, mjtNum*, int) = nullptr;
  void (*integrate_pos)(const mjModel*, mjtNum*, const mjtNum*, mjtNum) = nullptr;
  void (*differentiate_pos)(const mjModel*, mjtNum*, mjtNum, const mjtNum*, const mjtNum*) =
      nullptr;
  mjtNum (*geom_distance)(const mjModel*, mjData*, int, int, mjtNum, mjtNum*) = nullptr;
  void (*jac)(const mjModel*, const mjData*, mjtNum*, mjtNum*, const mjtNum*, int) = nullptr;
  mjtNum (*dist3)(const mjtNum*, const mjtNum*) = nullptr;
  void (*sub3)(mjtNum*, const mjtNum*, const mjtNum*) = nullptr;
  mjtNum (*normalize3)(mjtNum*) = nullptr;
  void (*sub_from)(mjtNum*, const mjtNum*, int) = nullptr;
  void (*mul_mat_t_vec)(mjtNum*, const mjtNum*, const mjtNum*, int, int) = nullptr;
  void (*scl)(mjtNum*, const mjtNum*, mjtNum, int) = nullptr;
  // solve_pose's search (pose.cpp): the same routines qpik/ik/solve/pose_search.py calls.
  mjtNum (*norm3)(const mjtNum*) = nullptr;
  void (*mat2quat)(mjtNum*, const mjtNum*) = nullptr;
  void (*neg_quat)(mjtNum*, const mjtNum*) = nullptr;
  void (*mul_quat)(mjtNum*, const mjtNum*, const mjtNum*) = nullptr;
  void (*quat2vel)(mjtNum*, const mjtNum*, mjtNum) = nullptr;
  void (*add_to_scl)(mjtNum*, const mjtNum*, mjtNum, int) = nullptr;
  void (*mul_mat_mat_t)(mjtNum*, const mjtNum*, const mjtNum*, int, int, int) = nullptr;
  void (*mul_mat_t_mat)(mjtNum*, const mjtNum*, const mjtNum*, int, int, int) = nullptr;
  int (*chol_factor)(mjtNum*, int, mjtNum) = nullptr;
  void (*chol_solve)(mjtNum*, const mjtNum*, const mjtNum*, int) = nullptr;
  std::string library_path;
};

// The bound functions (valid after a successful bind_mujoco).
const MjApi& mj();

// Bind to the library at `path` (already loaded by the mujoco package). Returns "" on
// success, else a one-line reason.
std::string bind_mujoco(const std::string& path);

// Frames of kind mjOBJ_BODY, mjOBJ_GEOM or mjOBJ_SITE: their count in m (-1 for another
// kind), their world rotations and positions in d.
inline int64_t frame_count(const mjModel* m, int64_t kind) {
  return kind == mjOBJ_BODY ? m->nbody : kind == mjOBJ_GEOM ? m->ngeom
                                       : kind == mjOBJ_SITE ? m->nsite : -1;
}
inline const double* frame_xmat(const mjData* d, int64_t kind) {
  return kind == mjOBJ_BODY ? d->xmat : kind == mjOBJ_GEOM ? d->geom_xmat : d->site_xmat;
}
inline const double* frame_xpos(const mjData* d, int64_t kind) {
  return kind == mjOBJ_BODY ? d->xpos : kind == mjOBJ_GEOM ? d->geom_xpos : d->site_xpos;
}

}  // namespace qpik
