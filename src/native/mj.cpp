#include "mj.hpp"

#include <dlfcn.h>

namespace qpik {

namespace {
MjApi g_api;

template <typename F>
bool sym(void* handle, const char* name, F*& out, std::string& err) {
  out = reinterpret_cast<F*>(dlsym(handle, name));
  if (!out) {
    err = std::string("symbol ") + name + " missing from libmujoco";
    return false;
  }
  return true;
}
}  // namespace

const MjApi& mj() { return g_api; }

std::string bind_mujoco(const std::string& path) {
  // RTLD_NOLOAD: only succeed when this very file is already loaded (by `import mujoco`),
  // so the extension shares the mujoco package's library, its globals and allocator.
  void* handle = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL | RTLD_NOLOAD);
  if (!handle) {
    const char* why = dlerror();
    return "libmujoco at " + path + " is not loaded by the mujoco package (" +
           (why ? why : "dlopen failed") + ")";
  }
  std::string err;
  MjApi api;
  if (!sym(handle, "mj_version", api.version, err) ||
      !sym(handle, "mj_versionString", api.version_string, err) ||
      !sym(handle, "mj_kinematics", api.kinematics, err) ||
      !sym(handle, "mj_comPos", api.com_pos, err) ||
      !sym(handle, "mj_jacSite", api.jac_site, err) ||
      !sym(handle, "mj_jacBody", api.jac_body, err) ||
      !sym(handle, "mj_jacGeom", api.jac_geom, err) ||
      !sym(handle, "mj_jacSubtreeCom", api.jac_subtree_com, err) ||
      !sym(handle, "mj_integratePos", api.integrate_pos, err) ||
      !sym(handle, "mj_differentiatePos", api.differentiate_pos, err) ||
      !sym(handle, "mj_geomDistance", api.geom_distance, err) ||
      !sym(handle, "mj_jac", api.jac, err) || !sym(handle, "mju_dist3", api.dist3, err) ||
      !sym(handle, "mju_sub3", api.sub3, err) ||
      !sym(handle, "mju_normalize3", api.normalize3, err) ||
      !sym(handle, "mju_subFrom", api.sub_from, err) ||
      !sym(handle, "mju_mulMatTVec", api.mul_mat_t_vec, err) ||
      !sym(handle, "mju_scl", api.scl, err) || !sym(handle, "mju_norm3", api.norm3, err) ||
      !sym(handle, "mju_mat2Quat", api.mat2quat, err) ||
      !sym(handle, "mju_negQuat", api.neg_quat, err) ||
      !sym(handle, "mju_mulQuat", api.mul_quat, err) ||
      !sym(handle, "mju_quat2Vel", api.quat2vel, err) ||
      !sym(handle, "mju_addToScl", api.add_to_scl, err) ||
      !sym(handle, "mju_mulMatMatT", api.mul_mat_mat_t, err) ||
      !sym(handle, "mju_mulMatTMat", api.mul_mat_t_mat, err) ||
      !sym(handle, "mju_cholFactor", api.chol_factor, err) ||
      !sym(handle, "mju_cholSolve", api.chol_solve, err)) {
    return err;
  }
  api.library_path = path;
  g_api = api;
  // The handle stays open for the life of the process, like the mujoco package's.
  return "";
}

}  // namespace qpik
