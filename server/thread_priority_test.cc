#include "server/thread_priority.h"

#include <gtest/gtest.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <thread>

namespace calib::server {
namespace {

int CurrentThreadNice() {
  return ::getpriority(PRIO_PROCESS, static_cast<id_t>(::syscall(SYS_gettid)));
}

TEST(ThreadPriorityTest, LowersOnlyTheCallingThread) {
  const int main_before = CurrentThreadNice();
  int before = 0, after = 0;
  std::thread background([&] {
    before = CurrentThreadNice();
    ASSERT_TRUE(LowerCurrentThreadPriority(3).ok());
    after = CurrentThreadNice();
  });
  background.join();
  EXPECT_EQ(before, main_before);  // a new thread starts at its creator's value
  EXPECT_EQ(after, std::min(before + 3, 19));
  EXPECT_EQ(CurrentThreadNice(), main_before);  // the rest of the process is unchanged
}

TEST(ThreadPriorityTest, ThreadsStartedFromALoweredThreadInheritIt) {
  int child = 0, expected = 0;
  std::thread background([&] {
    ASSERT_TRUE(LowerCurrentThreadPriority(2).ok());
    expected = CurrentThreadNice();
    std::thread inner([&] { child = CurrentThreadNice(); });
    inner.join();
  });
  background.join();
  EXPECT_EQ(child, expected);
}

TEST(ThreadPriorityTest, CapsAtTheLowestPriority) {
  int after = 0;
  std::thread background([&] {
    ASSERT_TRUE(LowerCurrentThreadPriority(19).ok());
    ASSERT_TRUE(LowerCurrentThreadPriority(19).ok());
    after = CurrentThreadNice();
  });
  background.join();
  EXPECT_EQ(after, 19);
}

TEST(ThreadPriorityTest, RefusesIncrementsOutsideTheRange) {
  EXPECT_EQ(LowerCurrentThreadPriority(-1).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(LowerCurrentThreadPriority(20).code(), absl::StatusCode::kInvalidArgument);
  const int before = CurrentThreadNice();
  EXPECT_TRUE(LowerCurrentThreadPriority(0).ok());
  EXPECT_EQ(CurrentThreadNice(), before);
}

}  // namespace
}  // namespace calib::server
