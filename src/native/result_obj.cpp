// The fast tick's result built natively (result_obj.hpp).
#include "result_obj.hpp"

#include <structmember.h>
#include <weakrefobject.h>

#include <string>

namespace nb = nanobind;

namespace qpik {

namespace {

// time.perf_counter() [s] without the call.
double perf_seconds() {
#if PY_VERSION_HEX >= 0x030D0000
  PyTime_t t = 0;
  (void)PyTime_PerfCounterRaw(&t);
  return PyTime_AsSecondsDouble(t);
#else
  return _PyTime_AsSecondsDouble(_PyTime_GetPerfCounter());
#endif
}

}  // namespace

void ResultMaker::bind(nb::handle cls, nb::handle ctx, nb::handle ok, nb::handle qp,
                       nb::handle clock, double stuck_v2, double stuck_e2) {
  if (!PyType_Check(cls.ptr())) throw nb::type_error("cls must be a type");
  if (!PyTuple_Check(ctx.ptr())) throw nb::type_error("ctx must be a tuple");
  if (!PyCallable_Check(clock.ptr())) throw nb::type_error("clock must be callable");
  static const char* const slots[kN] = {"status", "dt",  "solve_time", "tick_time",
                                        "iterations", "_rec", "_row", "_n_active",
                                        "_ctx", "overrun"};
  Py_ssize_t off[kN];
  for (int i = 0; i < kN; ++i) {
    nb::object d = nb::steal(PyObject_GetAttrString(cls.ptr(), slots[i]));
    if (!d.is_valid()) nb::raise_python_error();
    if (Py_TYPE(d.ptr()) != &PyMemberDescr_Type)
      throw nb::type_error((std::string("cls.") + slots[i] + " is not a slot").c_str());
    const PyMemberDef* m = reinterpret_cast<PyMemberDescrObject*>(d.ptr())->d_member;
    if (m->type != T_OBJECT_EX) throw nb::type_error("cls's slots must be object slots");
    off[i] = m->offset;
  }
  for (int i = 0; i < kN; ++i) off_[i] = off[i];
  cls_ = nb::borrow(cls);
  ctx_ = nb::borrow(ctx);
  ok_ = nb::borrow(ok);
  // Weakly: the Assembler owns the Tick that owns this (a strong reference would be a
  // cycle that Python's collector cannot see through the Tick).
  qp_ = nb::steal(PyWeakref_NewRef(qp.ptr(), nullptr));
  if (!qp_.is_valid()) nb::raise_python_error();
  clock_ = nb::borrow(clock);
  // time.perf_counter itself is read without a Python call (the same value: CPython's clock
  // and its conversion to seconds).
  nb::object pc = nb::module_::import_("time").attr("perf_counter");
  perf_counter_ = clock.ptr() == pc.ptr();
  names_[0] = nb::steal(PyUnicode_InternFromString("c_norm2"));
  names_[1] = nb::steal(PyUnicode_InternFromString("regularization"));
  names_[2] = nb::steal(PyUnicode_InternFromString("position_margin"));
  stuck_v2_ = stuck_v2;
  stuck_e2_ = stuck_e2;
}

PyObject* ResultMaker::make(double dt, double t_start, double solve_time, long iterations,
                            PyObject* records, int64_t row, long active, double mu,
                            double c_norm2, double margin) const {
  const double vals[3] = {c_norm2, mu, margin};
  PyObject* qp = PyWeakref_GetObject(qp_.ptr());  // borrowed; None once it is gone
  if (qp == nullptr) return nullptr;
  if (qp == Py_None) {
    PyErr_SetString(PyExc_RuntimeError, "Tick.run: the Assembler of set_result is gone");
    return nullptr;
  }
  for (int i = 0; i < 3; ++i) {
    PyObject* f = PyFloat_FromDouble(vals[i]);
    if (f == nullptr) return nullptr;
    const int err = PyObject_SetAttr(qp, names_[i].ptr(), f);
    Py_DECREF(f);
    if (err != 0) return nullptr;
  }
  auto* type = reinterpret_cast<PyTypeObject*>(cls_.ptr());
  PyObject* obj = type->tp_alloc(type, 0);  // as object.__new__(cls): every slot unset
  if (obj == nullptr) return nullptr;
  PyObject* now = perf_counter_ ? Py_NewRef(Py_None) : PyObject_CallNoArgs(clock_.ptr());
  const double t = now == nullptr ? 0.0 : perf_counter_ ? perf_seconds() : PyFloat_AsDouble(now);
  Py_XDECREF(now);
  PyObject* v[kN] = {
      Py_NewRef(ok_.ptr()),              PyFloat_FromDouble(dt),
      PyFloat_FromDouble(solve_time),    PyFloat_FromDouble(t - t_start),
      PyLong_FromLong(iterations),       Py_NewRef(records),
      PyLong_FromLongLong(row),          PyLong_FromLong(active),
      Py_NewRef(ctx_.ptr()),             Py_NewRef(Py_False)};
  bool ok = now != nullptr && !PyErr_Occurred();
  for (int i = 0; i < kN; ++i) {
    ok = ok && v[i] != nullptr;
    *reinterpret_cast<PyObject**>(reinterpret_cast<char*>(obj) + off_[i]) = v[i];
  }
  if (!ok) {  // the slots hold what was made (or NULL): freed with the object
    Py_DECREF(obj);
    return nullptr;
  }
  return obj;
}

}  // namespace qpik
