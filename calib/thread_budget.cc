#include "calib/thread_budget.h"

#include <algorithm>
#include <atomic>
#include <thread>
#include <utility>
#include <vector>

#include "calib/check.h"

namespace calib {

ThreadBudget::ThreadBudget(int slots) : slots_(slots) { CALIB_CHECK(slots >= 1); }

ThreadBudget::Lease::Lease(Lease&& other) noexcept
    : budget_(std::exchange(other.budget_, nullptr)), count_(std::exchange(other.count_, 0)) {}

ThreadBudget::Lease& ThreadBudget::Lease::operator=(Lease&& other) noexcept {
  if (this != &other) {
    Release();
    budget_ = std::exchange(other.budget_, nullptr);
    count_ = std::exchange(other.count_, 0);
  }
  return *this;
}

void ThreadBudget::Lease::Release() {
  if (budget_ != nullptr && count_ > 0) budget_->Give(count_);
  budget_ = nullptr;
  count_ = 0;
}

ThreadBudget::Lease ThreadBudget::Acquire() {
  absl::MutexLock lock(&mu_);
  mu_.Await(absl::Condition(
      +[](ThreadBudget* b) ABSL_EXCLUSIVE_LOCKS_REQUIRED(b->mu_) { return b->in_use_ < b->slots_; },
      this));
  ++in_use_;
  return Lease(this, 1);
}

ThreadBudget::Lease ThreadBudget::TryAcquire(int wanted) {
  absl::MutexLock lock(&mu_);
  const int granted = std::clamp(slots_ - in_use_, 0, std::max(wanted, 0));
  in_use_ += granted;
  return Lease(this, granted);
}

int ThreadBudget::in_use() const {
  absl::MutexLock lock(&mu_);
  return in_use_;
}

void ThreadBudget::Give(int count) {
  absl::MutexLock lock(&mu_);
  in_use_ -= count;
  CALIB_CHECK(in_use_ >= 0);
}

int ParallelFor(ThreadBudget* budget, int64_t num_chunks,
                const std::function<void(int worker, int64_t chunk)>& body, int max_threads) {
  if (num_chunks <= 0) return 1;
  const int wanted_extra = static_cast<int>(
      std::min<int64_t>(std::max(max_threads, 1) - 1, num_chunks - 1));
  ThreadBudget::Lease extra;
  if (budget != nullptr && wanted_extra > 0) extra = budget->TryAcquire(wanted_extra);
  // Chunks are taken in order from one counter: load balances, and which
  // worker ran a chunk does not change what the chunk computes.
  std::atomic<int64_t> next{0};
  auto run = [&](int worker) {
    for (int64_t c = next.fetch_add(1); c < num_chunks; c = next.fetch_add(1)) body(worker, c);
  };
  std::vector<std::thread> threads;
  threads.reserve(extra.count());
  for (int w = 1; w <= extra.count(); ++w) threads.emplace_back(run, w);
  run(0);
  for (std::thread& t : threads) t.join();
  return 1 + extra.count();
}

}  // namespace calib
