// The batch's native side (batch.hpp): the thread pool, and qpik._native.TickBatch, which
// runs one tick of many controllers (qpik.BatchController) in one call: each member's
// Tick.run, its inputs read with the GIL on the caller's thread while the pool's threads
// already run the ticks of the members read before, without it.
#include "batch.hpp"

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <pthread.h>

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

// The process's pool. A child made by fork() has none of the parent's threads: it starts a
// new pool (the parent's is abandoned there, with whatever state its locks were in).
Pool* the_pool = nullptr;
std::once_flag the_pool_once;

Pool& pool() {
  std::call_once(the_pool_once, [] {
    the_pool = new Pool();  // never destroyed (see Pool)
    pthread_atfork(nullptr, nullptr, [] { the_pool = new Pool(); });
  });
  return *the_pool;
}

// The columns of TickBatch.run's `out` rows: Tick.run's tuple, the outcome first (-1: an
// input needs the Python gather, -2: not run, the mask's 0), then 1 where the tick needs
// no Python (see TickBatch::bind_lazy), else 0.
constexpr int64_t kOutCols = 11;
// Members a pool thread claims at once (TickBatch::run).
constexpr int64_t kChunk = 8;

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

  // Fixes the arrays run() reads and writes (kept referenced; the caller changes their
  // entries between runs): member i ticks when mask[i] != 0, its record into records[i]
  // when it commits, Tick.run's numbers into out[i] (kOutCols); damping, tol2, bound_tol:
  // per member.
  void bind(CIdx mask, Arr records, Arr out, CArr damping, CArr tol2, CArr bound_tol) {
    const int64_t n = size();
    expect(mask, "mask", {n});
    expect(records, "records", {n, width_});
    expect(out, "out", {n, kOutCols});
    expect(damping, "damping", {n});
    expect(tol2, "tol2", {n});
    expect(bound_tol, "bound_tol", {n});
    mask_ = mask;
    records_ = records;
    out_ = out;
    damping_ = damping;
    tol2_ = tol2;
    bound_tol_ = bound_tol;
    bound_ = true;
  }

  // The lazy bookkeeping of qpik.BatchController (ik/control/batch.py): a member whose
  // tick committed, was steady (steady[i] != 0: its controller's last status OK, nothing
  // pending) and is no stall candidate (FastTick.step's test: |v|^2 < stuck_v2[i] and
  // |r|^2 dt dt > stuck_e2[i]) needs no Python: its q (records[i, q_offset:][:nq]) into
  // q_last[i], (mu, |c|^2, margin) into figures[i], stale[i] = 1, out[i, 10] = 1.
  void bind_lazy(CIdx steady, CArr stuck_v2, CArr stuck_e2, Arr q_last, Arr figures,
                 nb::ndarray<int64_t, nb::ndim<1>, nb::c_contig, nb::device::cpu> stale,
                 int64_t q_offset) {
    const int64_t n = size();
    expect(steady, "steady", {n});
    expect(stuck_v2, "stuck_v2", {n});
    expect(stuck_e2, "stuck_e2", {n});
    expect(q_last, "q_last", {n, -1});
    expect(figures, "figures", {n, 3});
    expect(stale, "stale", {n});
    const int64_t nq = static_cast<int64_t>(q_last.shape(1));
    if (q_offset < 0 || q_offset + nq > width_) bad("q_offset: q outside the record");
    steady_ = steady;
    stuck_v2_ = stuck_v2;
    stuck_e2_ = stuck_e2;
    q_last_ = q_last;
    figures_ = figures;
    stale_ = stale;
    q_offset_ = q_offset;
    nq_ = nq;
    lazy_ = true;
  }

  // One tick of every member (bind()'s arrays) with period dt [s] on `workers` threads.
  // Returns the members that need Python (out[i, 10] == 0).
  int64_t run(double dt, int workers) {
    if (!bound_ || !lazy_) throw nb::value_error("TickBatch.run before TickBatch.bind(_lazy)");
    if (workers < 1) bad("workers must be >= 1");
    const int64_t n = size();
    const int64_t* on = mask_.data();
    double* rec = records_.data();
    double* o = out_.data();
    const double* mu = damping_.data();
    const double* t2 = tol2_.data();
    const double* bt = bound_tol_.data();
    std::vector<char> read(static_cast<size_t>(n), 0);
    const Clock::time_point t0 = Clock::now();
    auto compute = [&](int64_t i) {
      double* row = o + i * kOutCols;
      if (!on[i] || !read[static_cast<size_t>(i)]) {
        std::fill(row, row + kOutCols, 0.0);
        row[0] = on[i] ? -1.0 : -2.0;
        return;
      }
      RunOut r;
      runs_[static_cast<size_t>(i)]->run_compute(dt, mu[i], t2[i], bt[i], r);
      const double vals[kOutCols] = {static_cast<double>(r.code), static_cast<double>(r.iterations),
                                     r.solve_time, r.norm2, r.r2, static_cast<double>(r.active),
                                     r.mu, r.c_norm2, r.margin, static_cast<double>(r.relaxed),
                                     0.0};
      std::copy(vals, vals + kOutCols, row);
      const bool stall = r.norm2 < stuck_v2_.data()[i] && r.r2 * dt * dt > stuck_e2_.data()[i];
      if (r.code == Outcome::kCommitted && steady_.data()[i] && !stall) {
        row[10] = 1.0;
        std::copy(rec + i * width_ + q_offset_, rec + i * width_ + q_offset_ + nq_,
                  q_last_.data() + i * nq_);
        double* f = figures_.data() + 3 * i;
        f[0] = r.mu;
        f[1] = r.c_norm2;
        f[2] = r.margin;
        stale_.data()[i] = 1;
      }
    };
    double inputs_s = 0.0;  // the caller's time in run_read (the part that holds the GIL)
    auto read_one = [&](int64_t i) {
      if (!on[i]) return;
      const Clock::time_point a = Clock::now();
      read[static_cast<size_t>(i)] = runs_[static_cast<size_t>(i)]->run_read(dt, rec + i * width_);
      inputs_s += seconds(a);
    };
    const int w = static_cast<int>(std::min<int64_t>(workers, n));
    if (w == 1) {  // member by member on the caller's thread, as a loop of Tick.run
      for (int64_t i = 0; i < n; ++i) {
        read_one(i);
        compute(i);
      }
      read_s_ = 0.0;
      inputs_s_ = inputs_s;
      run_s_ = seconds(t0);
      return eager(o);
    }
    // Members are claimed kChunk at a time: neighbours' rows of the outputs share cache
    // lines, so one thread ticks them (no false sharing between the threads' writes).
    std::atomic<int64_t> next{0}, ready{0};
    std::atomic<bool> abort{false};
    auto wait_read = [&](int64_t i) {
      while (ready.load(std::memory_order_acquire) <= i) {
        if (abort.load()) return false;
        std::this_thread::yield();
      }
      return !abort.load();
    };
    auto drain = [&] {
      for (;;) {
        const int64_t i = next.fetch_add(kChunk);
        if (i >= n) return;
        for (int64_t j = i, end = std::min(n, i + kChunk); j < end; ++j) {
          if (!wait_read(j)) return;
          compute(j);
        }
      }
    };
    auto read_to = [&](int64_t& r, int64_t until) {
      for (; r < until; ++r) {
        read_one(r);
        ready.store(r + 1, std::memory_order_release);
      }
    };
    // The caller's thread reads ahead of the ticks claimed so far (a few chunks per
    // worker: enough that no thread waits, near enough that a member is still in cache
    // when it runs), ticking one chunk between reads; when every member is read it
    // releases the GIL and ticks like the pool's threads.
    const int64_t ahead = 2 * kChunk * static_cast<int64_t>(w);
    pool().run(w, [&](int slot) {
      if (slot != 0) {
        drain();
        return;
      }
      int64_t r = 0;
      try {
        while (r < n) {
          read_to(r, std::min(n, next.load() + ahead));
          if (r == n) break;
          const int64_t i = next.fetch_add(kChunk);
          if (i >= n) continue;  // every tick claimed: read the rest for the threads waiting
          const int64_t end = std::min(n, i + kChunk);
          read_to(r, end);  // the pool's threads may have claimed past the reads
          for (int64_t j = i; j < end; ++j) compute(j);  // (the core releases the GIL)
        }
      } catch (...) {
        abort.store(true);
        throw;
      }
      read_s_ = seconds(t0);
      inputs_s_ = inputs_s;
      ReleaseIfHeld nogil;
      drain();
    });
    run_s_ = seconds(t0);
    return eager(o);
  }

  // The last run's wall times [s]: until every input was read on the caller's thread (0
  // with one worker: reads and ticks interleave), the whole run, and the time spent in the
  // reads alone (the part of a run that holds the GIL: it does not spread over workers).
  nb::tuple times() const { return nb::make_tuple(read_s_, run_s_, inputs_s_); }

 private:
  using Clock = std::chrono::steady_clock;
  int64_t eager(const double* o) const {
    int64_t count = 0;
    for (int64_t i = 0; i < size(); ++i) count += o[i * kOutCols + 10] == 0.0;
    return count;
  }

  static double seconds(Clock::time_point t0) {
    return std::chrono::duration<double>(Clock::now() - t0).count();
  }

  std::vector<TickRun*> runs_;
  std::vector<nb::object> refs_;  // keep the ticks alive
  int64_t width_ = 0;
  double read_s_ = 0.0, run_s_ = 0.0, inputs_s_ = 0.0;
  bool bound_ = false;
  CIdx mask_;
  Arr records_, out_;
  CArr damping_, tol2_, bound_tol_;
  bool lazy_ = false;
  CIdx steady_;
  CArr stuck_v2_, stuck_e2_;
  Arr q_last_, figures_;
  nb::ndarray<int64_t, nb::ndim<1>, nb::c_contig, nb::device::cpu> stale_;
  int64_t q_offset_ = 0, nq_ = 0;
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
                   "The last run's wall times [s]: (until every input was read on the "
                   "caller's thread, 0 with one worker; the whole run; the reads alone).")
      .def("bind", &TickBatch::bind, "mask"_a.noconvert(), "records"_a.noconvert(),
           "out"_a.noconvert(), "damping"_a.noconvert(), "tol2"_a.noconvert(),
           "bound_tol"_a.noconvert(),
           "Fix the arrays run() reads (mask (n,): tick member i when mask[i] != 0; "
           "damping, tol2, bound_tol (n,)) and writes (records (n, record_width): a "
           "committed member's record; out (n, 10): Tick.run's numbers, outcome first, -1: "
           "an input needs the Python gather, -2: masked).")
      .def("bind_lazy", &TickBatch::bind_lazy, "steady"_a.noconvert(),
           "stuck_v2"_a.noconvert(), "stuck_e2"_a.noconvert(), "q_last"_a.noconvert(),
           "figures"_a.noconvert(), "stale"_a.noconvert(), "q_offset"_a,
           "Fix the arrays of the batch's lazy bookkeeping (a committed steady member that "
           "is no stall candidate: its q into q_last, (mu, |c|^2, margin) into figures, "
           "stale = 1, out[i, 10] = 1).")
      .def("run", &TickBatch::run, "dt"_a, "workers"_a,
           "Tick.run of every member i with mask[i] != 0 (bind()'s arrays) with period dt "
           "[s] on `workers` threads: the caller's reads the inputs with the GIL, the "
           "ticks run without it. Returns how many members need Python (out[:, 10] == 0).");
}

}  // namespace qpik
