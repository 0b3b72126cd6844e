// The fast tick's inputs read from the tasks' Python objects (sources.hpp).
#include "sources.hpp"

#include <cstring>

#include "mj.hpp"
#include "npy.hpp"
#include "tick.hpp"

namespace nb = nanobind;

namespace qpik {

namespace {

// Reading the tasks' inputs from Python objects (with the GIL): n doubles from a
// C-contiguous float64 buffer of shape (n,), a float from a number. False (the Python
// error cleared) for anything else: the caller then gathers in Python.
// An exact numpy.ndarray of the canonical float64 dtype is read from numpy's array
// header (npy.hpp), which skips the buffer protocol's export (most of the cost of reading
// a small array).
bool copy_doubles(PyObject* obj, double* dst, Py_ssize_t n) {
  if (obj == nullptr) {
    PyErr_Clear();
    return false;
  }
  if (const npy::ArrayHead* a = npy::vector_f64(obj, n)) {
    std::memcpy(dst, a->data, static_cast<size_t>(n) * sizeof(double));
    Py_DECREF(obj);
    return true;
  }
  Py_buffer v;
  if (PyObject_GetBuffer(obj, &v, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) != 0) {
    PyErr_Clear();
    Py_DECREF(obj);
    return false;
  }
  const char* f = v.format;
  const bool f64 = f != nullptr && ((f[0] == 'd' && f[1] == 0) ||
                                    ((f[0] == '<' || f[0] == '=') && f[1] == 'd' && f[2] == 0));
  const bool ok = f64 && v.itemsize == 8 && v.ndim == 1 && v.shape != nullptr &&
                  v.shape[0] == n;
  if (ok) std::memcpy(dst, v.buf, static_cast<size_t>(n) * sizeof(double));
  PyBuffer_Release(&v);
  Py_DECREF(obj);
  return ok;
}

bool get_double(PyObject* obj, double* out) {
  if (obj == nullptr) {
    PyErr_Clear();
    return false;
  }
  const double x = PyFloat_AsDouble(obj);
  Py_DECREF(obj);
  if (x == -1.0 && PyErr_Occurred()) {
    PyErr_Clear();
    return false;
  }
  *out = x;
  return true;
}

// The attribute names run() reads, interned once.
struct Names {
  PyObject *target_world, *wxyz_xyz, *cost, *gain, *lm_damping, *target_com, *target_q;
};
const Names& names() {
  static const Names n{PyUnicode_InternFromString("transform_target_to_world"),
                       PyUnicode_InternFromString("wxyz_xyz"),
                       PyUnicode_InternFromString("cost"),
                       PyUnicode_InternFromString("gain"),
                       PyUnicode_InternFromString("lm_damping"),
                       PyUnicode_InternFromString("target_com"),
                       PyUnicode_InternFromString("target_q")};
  return n;
}

}  // namespace

void TaskSources::bind(nb::list frames, nb::object com, nb::object posture, int nq, int nv) {
  npy::refs();  // numpy's types, looked up once with the GIL
  frames_.clear();
  for (nb::handle h : frames) frames_.push_back(nb::borrow(h));
  com_ = com;
  posture_ = posture;
  q_tgt_.assign(static_cast<size_t>(nq), 0.0);
  p_cost_.assign(static_cast<size_t>(nv), 0.0);
}

  // The tasks' inputs into the workspace, as Assembler._prepare writes them in Python
  // (frames: target, cost, gain and LM damping; CoM: target, cost, gain, LM damping;
  // posture: cost^2 mask, cost^2 mask gain scale, its target and, off hinge-and-slide
  // models, its error by mj_differentiatePos). False when an input is not as expected.
bool TaskSources::read(double* ws, const int64_t* L, int64_t mode, bool com, double scale,
                       const mjModel* m, const mjData* d, double* post_lm) {
    const Names& n = names();
    for (size_t f = 0; f < frames_.size(); ++f) {
      PyObject* task = frames_[f].ptr();
      PyObject* T = PyObject_GetAttr(task, n.target_world);
      if (T == nullptr || T == Py_None) {
        Py_XDECREF(T);
        PyErr_Clear();
        return false;
      }
      PyObject* a = PyObject_GetAttr(T, n.wxyz_xyz);
      Py_DECREF(T);
      double* gl = ws + L[L_GL] + 2 * f;
      if (!copy_doubles(a, ws + L[L_TGT] + 7 * f, 7) ||
          !copy_doubles(PyObject_GetAttr(task, n.cost), ws + L[L_COST] + 6 * f, 6) ||
          !get_double(PyObject_GetAttr(task, n.gain), gl) ||
          !get_double(PyObject_GetAttr(task, n.lm_damping), gl + 1))
        return false;
    }
    if (com) {
      PyObject* task = com_.ptr();
      PyObject* t = PyObject_GetAttr(task, n.target_com);
      if (t == Py_None) {
        Py_DECREF(t);
        return false;
      }
      double* cin = ws + L[L_CIN];
      if (!copy_doubles(t, cin, 3) || !copy_doubles(PyObject_GetAttr(task, n.cost), cin + 3, 3) ||
          !get_double(PyObject_GetAttr(task, n.gain), cin + 6) ||
          !get_double(PyObject_GetAttr(task, n.lm_damping), cin + 7))
        return false;
    }
    if (mode != POSTURE_NONE) {
      PyObject* task = posture_.ptr();
      const int64_t nv = m->nv, nq = m->nq;
      PyObject* t = PyObject_GetAttr(task, n.target_q);
      if (t == Py_None) {
        Py_DECREF(t);
        return false;
      }
      double gain = 0.0, lm = 0.0;
      if (!copy_doubles(t, q_tgt_.data(), nq) ||
          !copy_doubles(PyObject_GetAttr(task, n.cost), p_cost_.data(), nv) ||
          !get_double(PyObject_GetAttr(task, n.gain), &gain) ||
          !get_double(PyObject_GetAttr(task, n.lm_damping), &lm))
        return false;
      const double* mask = ws + L[L_MASK];
      double* d2 = ws + L[L_D2P];
      double* coef = ws + L[L_COEF];
      const double gs = gain * scale;
      for (int64_t i = 0; i < nv; ++i) {
        const double c = p_cost_[static_cast<size_t>(i)];
        d2[i] = (c * c) * mask[i];
        coef[i] = d2[i] * gs;
      }
      if (mode == POSTURE_GIVEN)
        mj().differentiate_pos(m, ws + L[L_PE], 1.0, q_tgt_.data(), d->qpos);
      *post_lm = lm * gain * gain;
    }
    return true;
  }

}  // namespace qpik
