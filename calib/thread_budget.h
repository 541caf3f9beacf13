// ThreadBudget: the engine's share of the process-wide core budget, as slots
// that running work leases, so that one job alone uses every core and two
// jobs share them without ever running more threads than there are cores.
//
// Contract: a job (or any engine task) holds one base slot for as long as it
// runs (Acquire, which blocks until a slot is free); a parallel section asks
// for extra slots on top (TryAcquire, never blocks, may grant none) and gives
// them back when it ends. So the threads doing engine work never exceed
// slots(); a job that starts while another holds extras waits until that
// section ends (sections are one stage's pass: well under a second to a few
// seconds on the reference session), and from then on each gets one slot.
//
// ParallelFor runs a loop over fixed-size chunks on the caller plus the
// extra threads it could lease. Chunks are fixed by the caller, not by the
// thread count, so a loop whose chunks are independent gives the same result
// with any number of threads (deterministic tests, reproducible jobs).
//
// Example:
//   ThreadBudget budget(2);
//   ThreadBudget::Lease base = budget.Acquire();  // the job's own thread
//   ParallelFor(&budget, num_chunks, [&](int worker, int64_t chunk) { ... });
#ifndef CALIB_CALIB_THREAD_BUDGET_H_
#define CALIB_CALIB_THREAD_BUDGET_H_

#include <cstdint>
#include <functional>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"

namespace calib {

class ThreadBudget {
 public:
  // Slots available to engine work (>= 1; CHECKed: the caller validated it).
  explicit ThreadBudget(int slots);
  ThreadBudget(const ThreadBudget&) = delete;
  ThreadBudget& operator=(const ThreadBudget&) = delete;

  // Slots held until destruction (or Release); movable, count() may be 0.
  class Lease {
   public:
    Lease() = default;
    Lease(Lease&& other) noexcept;
    Lease& operator=(Lease&& other) noexcept;
    ~Lease() { Release(); }
    int count() const { return count_; }
    void Release();

   private:
    friend class ThreadBudget;
    Lease(ThreadBudget* budget, int count) : budget_(budget), count_(count) {}
    ThreadBudget* budget_ = nullptr;
    int count_ = 0;
  };

  // One slot; blocks until one is free.
  Lease Acquire();
  // Up to `wanted` slots (>= 0) without waiting: as many as are free now.
  Lease TryAcquire(int wanted);

  int slots() const { return slots_; }
  int in_use() const;

 private:
  void Give(int count);

  const int slots_;
  mutable absl::Mutex mu_;
  int in_use_ ABSL_GUARDED_BY(mu_) = 0;
};

// Workers a ParallelFor on `budget` can use at most (its slots; 1 without a
// budget): size per-worker scratch (an mjData, a solver) with it.
inline int MaxWorkers(const ThreadBudget* budget) {
  return budget != nullptr ? budget->slots() : 1;
}

// Chunks of `per_chunk` (>= 1) items covering `items` items, the last one
// short.
inline int64_t NumChunks(int64_t items, int64_t per_chunk) {
  return (items + per_chunk - 1) / per_chunk;
}

// Calls body(worker, chunk) for every chunk in [0, num_chunks), on the
// calling thread and on up to max_threads - 1 extra threads leased from
// `budget` (null: the caller alone). worker in [0, threads used) tells the
// body which per-thread scratch (e.g. an mjData) to use; each chunk runs
// exactly once, on one worker. Returns the number of threads used. The body
// must not throw.
int ParallelFor(ThreadBudget* budget, int64_t num_chunks,
                const std::function<void(int worker, int64_t chunk)>& body, int max_threads = 64);

}  // namespace calib

#endif  // CALIB_CALIB_THREAD_BUDGET_H_
