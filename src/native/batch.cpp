// The batch's native side (batch.hpp): the thread pool, and qpik._native.TickBatch, which
// runs one tick of many controllers (qpik.BatchController) in one call: each member's
// Tick.run, its inputs read with the GIL on the caller's thread while the pool's threads
// already run the ticks of the members read before, without it.
#include "batch.hpp"

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <exception>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "args.hpp"
#include "layout.hpp"

namespace nb = nanobind;
using namespace nb::literals;

namespace qpik {

namespace {

using args::Arr;
using args::CArr;
using args::CIdx;
using args::expect;

// Threads that wait for a job, started on first use and kept for the process's life (the
// pool is never destroyed: its threads block on a condition variable at exit).
class Pool {
 public:
  void run(int workers, const std::function<void(int)>& job) {
    std::unique_lock<std::mutex> one(serial_, std::defer_lock);
    if (PyGILState_Check()) {
      nb::gil_scoped_release nogil;  // another Python thread may hold the pool: wait freely
      one.lock();
    } else {
      one.lock();
    }
    const int extra = std::max(0, workers - 1);
    {
      std::lock_guard<std::mutex> lock(m_);
      while (static_cast<int>(threads_.size()) < extra) {
        const int slot = static_cast<int>(threads_.size()) + 1;
        threads_.emplace_back([this, slot] { loop(slot); });
      }
      job_ = &job;
      want_ = extra;
      running_ = extra;
      error_ = nullptr;
      ++generation_;
    }
    cv_.notify_all();
    std::exception_ptr mine;
    try {
      job(0);
    } catch (...) {
      mine = std::current_exception();
    }
    std::exception_ptr theirs;
    {
      std::unique_lock<std::mutex> lock(m_);
      done_.wait(lock, [this] { return running_ == 0; });
      theirs = error_;
      job_ = nullptr;
    }
    if (mine) std::rethrow_exception(mine);
    if (theirs) std::rethrow_exception(theirs);
  }

 private:
  void loop(int slot) {
    int64_t seen = 0;
    for (;;) {
      const std::function<void(int)>* job;
      {
        std::unique_lock<std::mutex> lock(m_);
        cv_.wait(lock, [&] { return generation_ != seen && slot <= want_; });
        seen = generation_;
        job = job_;
      }
      std::exception_ptr err;
      try {
        (*job)(slot);
      } catch (...) {
        err = std::current_exception();
      }
      std::lock_guard<std::mutex> lock(m_);
      if (err && !error_) error_ = err;
      if (--running_ == 0) done_.notify_all();
    }
  }

  std::mutex serial_;  // one run at a time
  std::mutex m_;
  std::condition_variable cv_, done_;
  std::vector<std::thread> threads_;
  const std::function<void(int)>* job_ = nullptr;
  int want_ = 0, running_ = 0;
  int64_t generation_ = 0;
  std::exception_ptr error_;
};

Pool& pool() {
  static Pool* p = new Pool();  // never destroyed (see Pool)
  return *p;
}

// The columns of TickBatch.run's `out` rows: Tick.run's tuple, the outcome first (-1: an
// input needs the Python gather, -2: not run, the mask's 0).
constexpr int64_t kOutCols = 10;

// One tick of many members, each a Tick bound to its controller (Tick.set_sources done).
class TickBatch {
 public:
  explicit TickBatch(nb::list ticks) {
    for (nb::handle h : ticks) {
      runs_.push_back(&tick_run(h));
      refs_.push_back(nb::borrow(h));
    }
    if (runs_.empty()) bad("TickBatch needs at least one Tick");
    width_ = runs_[0]->record_width();
    for (const TickRun* r : runs_)
      if (r->record_width() != width_) bad("TickBatch: the ticks' record widths differ");
  }

  int64_t size() const { return static_cast<int64_t>(runs_.size()); }
  int64_t width() const { return width_; }

  // Member i's tick when mask[i] != 0: its record into records[i], Tick.run's numbers into
  // out[i] (kOutCols). damping, tol2, bound_tol: per member; dt [s] for all.
  void run(CIdx mask, Arr records, Arr out, double dt, CArr damping, CArr tol2, CArr bound_tol,
           int workers) {
    const int64_t n = size();
    expect(mask, "mask", {n});
    expect(records, "records", {n, width_});
    expect(out, "out", {n, kOutCols});
    expect(damping, "damping", {n});
    expect(tol2, "tol2", {n});
    expect(bound_tol, "bound_tol", {n});
    if (workers < 1) bad("workers must be >= 1");
    const int64_t* on = mask.data();
    double* rec = records.data();
    double* o = out.data();
    const double* mu = damping.data();
    const double* t2 = tol2.data();
    const double* bt = bound_tol.data();
    std::vector<char> read(static_cast<size_t>(n), 0);
    const Clock::time_point t0 = Clock::now();
    auto compute = [&](int64_t i) {
      double* row = o + i * kOutCols;
      if (!on[i] || !read[static_cast<size_t>(i)]) {
        row[0] = on[i] ? -1.0 : -2.0;
        return;
      }
      RunOut r;
      runs_[static_cast<size_t>(i)]->run_compute(dt, mu[i], t2[i], bt[i], r);
      const double vals[kOutCols] = {static_cast<double>(r.code), static_cast<double>(r.iterations),
                                     r.solve_time, r.norm2, r.r2, static_cast<double>(r.active),
                                     r.mu, r.c_norm2, r.margin, static_cast<double>(r.relaxed)};
      std::copy(vals, vals + kOutCols, row);
    };
    auto read_one = [&](int64_t i) {
      if (on[i]) read[static_cast<size_t>(i)] = runs_[static_cast<size_t>(i)]->run_read(dt, rec + i * width_);
    };
    const int w = static_cast<int>(std::min<int64_t>(workers, n));
    if (w == 1) {  // member by member on the caller's thread, as a loop of Tick.run
      for (int64_t i = 0; i < n; ++i) {
        read_one(i);
        compute(i);
      }
      read_s_ = 0.0;
      run_s_ = seconds(t0);
      return;
    }
    std::atomic<int64_t> next{0}, ready{0};
    std::atomic<bool> abort{false};
    auto drain = [&] {
      for (;;) {
        const int64_t i = next.fetch_add(1);
        if (i >= n) return;
        while (ready.load(std::memory_order_acquire) <= i) {
          if (abort.load()) return;
          std::this_thread::yield();
        }
        if (abort.load()) return;
        compute(i);
      }
    };
    // The caller's thread reads ahead of the ticks claimed so far (a few per worker:
    // enough that no thread waits, near enough that a member is still in cache when it
    // runs), computing one tick between reads; when every member is read it releases the
    // GIL and runs ticks like the pool's threads.
    const int64_t ahead = 2 * static_cast<int64_t>(w);
    pool().run(w, [&](int slot) {
      if (slot != 0) {
        drain();
        return;
      }
      int64_t r = 0;
      try {
        while (r < n) {
          const int64_t until = std::min(n, next.load() + ahead);
          for (; r < until; ++r) {
            read_one(r);
            ready.store(r + 1, std::memory_order_release);
          }
          if (r == n) break;
          const int64_t i = next.fetch_add(1);
          if (i < n) compute(i);  // i < r: read (the core releases the GIL meanwhile)
        }
      } catch (...) {
        abort.store(true);
        throw;
      }
      read_s_ = seconds(t0);
      ReleaseIfHeld nogil;
      drain();
    });
    run_s_ = seconds(t0);
  }

  // The last run's wall times [s]: the inputs read on the caller's thread (0 with one
  // worker: read and ticks interleave), and the whole run.
  nb::tuple times() const { return nb::make_tuple(read_s_, run_s_); }

 private:
  using Clock = std::chrono::steady_clock;
  static double seconds(Clock::time_point t0) {
    return std::chrono::duration<double>(Clock::now() - t0).count();
  }

  std::vector<TickRun*> runs_;
  std::vector<nb::object> refs_;  // keep the ticks alive
  int64_t width_ = 0;
  double read_s_ = 0.0, run_s_ = 0.0;
};

}  // namespace

void pool_run(int workers, const std::function<void(int)>& job) { pool().run(workers, job); }

int hardware_threads() {
  const unsigned n = std::thread::hardware_concurrency();
  return n == 0 ? 1 : static_cast<int>(n);
}

void bind_batch(nb::module_& m) {
  m.def("hardware_threads", &hardware_threads,
        "The machine's hardware threads (std::thread::hardware_concurrency, at least 1).");
  nb::class_<TickBatch>(m, "TickBatch")
      .def(nb::init<nb::list>(), "ticks"_a,
           "One tick of many controllers: their Ticks (each bound, with its sources set; "
           "the same record width).")
      .def_prop_ro("size", &TickBatch::size, "Members.")
      .def_prop_ro("record_width", &TickBatch::width, "Width of a member's record row.")
      .def_prop_ro("times", &TickBatch::times,
                   "The last run's wall times [s]: (inputs read on the caller's thread, 0 "
                   "with one worker; the whole run).")
      .def("run", &TickBatch::run, "mask"_a.noconvert(), "records"_a.noconvert(),
           "out"_a.noconvert(), "dt"_a, "damping"_a.noconvert(), "tol2"_a.noconvert(),
           "bound_tol"_a.noconvert(), "workers"_a,
           "Tick.run of every member i with mask[i] != 0 on `workers` threads (the caller's "
           "reads the inputs with the GIL, the ticks run without it): the record into "
           "records[i] when it commits, Tick.run's numbers into out[i] (outcome, "
           "iterations, solve time [s], |v|^2, |r_task|^2, active set, mu, |c|^2, position "
           "margin, relaxed; outcome -1: an input needs the Python gather, -2: masked).");
}

}  // namespace qpik
