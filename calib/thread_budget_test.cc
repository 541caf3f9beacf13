#include "calib/thread_budget.h"

#include <atomic>
#include <thread>
#include <vector>

#include "gtest/gtest.h"

namespace calib {
namespace {

TEST(ThreadBudgetTest, TryAcquireGrantsOnlyWhatIsFree) {
  ThreadBudget budget(3);
  ThreadBudget::Lease base = budget.Acquire();
  EXPECT_EQ(base.count(), 1);
  ThreadBudget::Lease extra = budget.TryAcquire(5);
  EXPECT_EQ(extra.count(), 2);
  EXPECT_EQ(budget.TryAcquire(1).count(), 0);
  EXPECT_EQ(budget.in_use(), 3);
  extra.Release();
  EXPECT_EQ(budget.in_use(), 1);
  {
    ThreadBudget::Lease moved = budget.TryAcquire(1);
    ThreadBudget::Lease target = std::move(moved);
    EXPECT_EQ(moved.count(), 0);
    EXPECT_EQ(target.count(), 1);
    EXPECT_EQ(budget.in_use(), 2);
  }
  EXPECT_EQ(budget.in_use(), 1);
}

TEST(ThreadBudgetTest, AcquireWaitsForAReleasedSlot) {
  ThreadBudget budget(1);
  ThreadBudget::Lease held = budget.Acquire();
  std::atomic<bool> got{false};
  std::thread waiter([&] {
    ThreadBudget::Lease mine = budget.Acquire();
    got = true;
    EXPECT_EQ(budget.in_use(), 1);  // never two holders of one slot
  });
  EXPECT_FALSE(got.load());  // cannot have passed: the only slot is held
  held.Release();
  waiter.join();
  EXPECT_TRUE(got.load());
  EXPECT_EQ(budget.in_use(), 0);
}

TEST(ParallelForTest, EveryChunkRunsOnceOnFreeSlotsOnly) {
  ThreadBudget budget(4);
  ThreadBudget::Lease base = budget.Acquire();
  std::vector<std::atomic<int>> runs(1000);
  std::atomic<int> max_worker{0};
  const int used = ParallelFor(&budget, 1000, [&](int worker, int64_t chunk) {
    ++runs[chunk];
    int seen = max_worker.load();
    while (worker > seen && !max_worker.compare_exchange_weak(seen, worker)) {
    }
  });
  EXPECT_EQ(used, 4);
  EXPECT_LT(max_worker.load(), used);
  for (const auto& r : runs) ASSERT_EQ(r.load(), 1);
  EXPECT_EQ(budget.in_use(), 1);  // the extras went back

  // With every slot taken the caller runs the loop alone.
  ThreadBudget::Lease rest = budget.TryAcquire(3);
  EXPECT_EQ(ParallelFor(&budget, 10, [&](int worker, int64_t) { EXPECT_EQ(worker, 0); }), 1);
  // No budget: the caller alone; no chunks: nothing runs.
  EXPECT_EQ(ParallelFor(nullptr, 10, [](int worker, int64_t) { EXPECT_EQ(worker, 0); }), 1);
  EXPECT_EQ(ParallelFor(&budget, 0, [](int, int64_t) { ADD_FAILURE(); }), 1);
}

TEST(ParallelForTest, MaxThreadsCapsTheLease) {
  ThreadBudget budget(8);
  EXPECT_EQ(ParallelFor(&budget, 100, [](int, int64_t) {}, /*max_threads=*/2), 2);
  EXPECT_EQ(ParallelFor(&budget, 1, [](int, int64_t) {}), 1);  // one chunk, one thread
}

}  // namespace
}  // namespace calib
