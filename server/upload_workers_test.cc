#include "server/upload_workers.h"

#include <gtest/gtest.h>

#include <set>
#include <thread>
#include <vector>

#include "absl/synchronization/mutex.h"

namespace calib::server {
namespace {

TEST(UploadWorkersTest, OneThreadRunsTasksInOrderAndDrainsOnDestruction) {
  std::vector<int> order;  // written by the one worker only
  {
    UploadWorkers workers(1);
    for (int i = 0; i < 100; ++i) workers.Run([&order, i] { order.push_back(i); });
  }
  ASSERT_EQ(order.size(), 100u);
  for (int i = 0; i < 100; ++i) EXPECT_EQ(order[i], i);
}

TEST(UploadWorkersTest, RunsAsManyTasksAtOnceAsItHasThreads) {
  // Each task waits until all have started: this only finishes if the
  // three run concurrently.
  constexpr int kThreads = 3;
  absl::Mutex mu;
  int started = 0;
  {
    UploadWorkers workers(kThreads);
    for (int i = 0; i < kThreads; ++i) {
      workers.Run([&] {
        absl::MutexLock lock(&mu);
        ++started;
        auto all = [&]() { return started == kThreads; };
        mu.Await(absl::Condition(&all));
      });
    }
  }
  EXPECT_EQ(started, kThreads);
}

TEST(UploadWorkersTest, ATaskMayQueueAnotherDuringTheDrain) {
  int runs = 0;
  {
    UploadWorkers workers(1);
    workers.Run([&] {
      ++runs;
      workers.Run([&] { ++runs; });
    });
  }
  EXPECT_EQ(runs, 2);
}

TEST(UploadWorkersTest, EachThreadRunsTheStartHookBeforeAnyTask) {
  constexpr int kThreads = 3;
  absl::Mutex mu;
  std::set<std::thread::id> started;  // threads that ran the hook
  bool task_saw_hook = true;
  {
    UploadWorkers workers(kThreads, [&] {
      absl::MutexLock lock(&mu);
      started.insert(std::this_thread::get_id());
    });
    for (int i = 0; i < 50; ++i) {
      workers.Run([&] {
        absl::MutexLock lock(&mu);
        task_saw_hook = task_saw_hook && started.count(std::this_thread::get_id()) == 1;
      });
    }
  }
  EXPECT_EQ(started.size(), static_cast<size_t>(kThreads));
  EXPECT_EQ(started.count(std::this_thread::get_id()), 0u);
  EXPECT_TRUE(task_saw_hook);
}

}  // namespace
}  // namespace calib::server
