// The job pool's fairness rule and its engine-task queue (RunTask) on a real
// database with no jobs. (The pool with real jobs is tested end to end in
// tests/calibration_e2e_test.cc.)
#include "server/calibration_jobs.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <thread>

#include "absl/synchronization/notification.h"

namespace calib::server {
namespace {

storage::CalibrationRow Row(const std::string& robot, const std::string& id) {
  storage::CalibrationRow r;
  r.robot_id = robot;
  r.id = id;
  return r;
}

// The order a single worker would run a queue in, simulating its bookkeeping.
std::vector<std::string> RunOrder(std::vector<storage::CalibrationRow> queued) {
  absl::flat_hash_map<std::string, int> running;
  absl::flat_hash_map<std::string, uint64_t> served;
  absl::flat_hash_map<std::string, bool> claimed;
  std::vector<std::string> order;
  uint64_t seq = 0;
  while (true) {
    const int i = internal::PickFair(queued, running, served, claimed);
    if (i < 0) break;
    order.push_back(queued[i].robot_id + "/" + queued[i].id);
    served[queued[i].robot_id] = ++seq;
    queued.erase(queued.begin() + i);
  }
  return order;
}

// Robot a queued three jobs before robot b queued one: b's job runs second,
// not last, and each robot's own jobs keep their order.
TEST(PickFair, AlternatesRobotsAndKeepsEachRobotsOrder) {
  const std::vector<std::string> order =
      RunOrder({Row("a", "1"), Row("a", "2"), Row("a", "3"), Row("b", "1")});
  EXPECT_EQ(order, (std::vector<std::string>{"a/1", "b/1", "a/2", "a/3"}));
}

// A robot with a job running waits behind a robot with none; claimed jobs
// are skipped; an empty queue gives -1.
TEST(PickFair, PrefersRobotsWithFewerRunningJobs) {
  const std::vector<storage::CalibrationRow> queued = {Row("a", "2"), Row("b", "1")};
  EXPECT_EQ(internal::PickFair(queued, {{"a", 1}}, {}, {}), 1);
  EXPECT_EQ(internal::PickFair(queued, {}, {}, {}), 0);
  EXPECT_EQ(internal::PickFair(queued, {}, {}, {{"a/2", true}}), 1);
  EXPECT_EQ(internal::PickFair({}, {}, {}, {}), -1);
}

TEST(JobsOptions, ValidateNamesTheField) {
  JobsOptions o;
  o.workers = 0;
  absl::Status s = o.Validate();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("workers = 0"), std::string::npos) << s;
  o = {};
  o.max_attempts = 0;
  s = o.Validate();
  EXPECT_NE(s.message().find("max_attempts = 0"), std::string::npos) << s;
  o = {};
  o.max_waiting_tasks = 0;
  s = o.Validate();
  EXPECT_NE(s.message().find("max_waiting_tasks = 0"), std::string::npos) << s;
}

class RunTaskTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const std::string dir = ::testing::TempDir() + "/run_task_test";
    std::filesystem::remove_all(dir);
    std::filesystem::create_directories(dir);
    absl::StatusOr<std::unique_ptr<storage::Database>> db =
        storage::Database::Open({.path = dir + "/calib.db"});
    ASSERT_TRUE(db.ok()) << db.status();
    db_ = *std::move(db);
    jobs_ = std::make_unique<CalibrationJobs>(db_.get(),
                                              JobsOptions{.workers = 1, .max_waiting_tasks = 1});
    ASSERT_TRUE(jobs_->Start().ok());
  }
  void TearDown() override {
    jobs_.reset();
    db_.reset();
  }
  std::unique_ptr<storage::Database> db_;
  std::unique_ptr<CalibrationJobs> jobs_;
};

// A task runs on a worker thread, not the caller's, and RunTask returns
// after it ran.
TEST_F(RunTaskTest, RunsOnAWorker) {
  std::thread::id ran_on;
  ASSERT_TRUE(jobs_->RunTask("t", [&] { ran_on = std::this_thread::get_id(); },
                             absl::InfiniteFuture())
                  .ok());
  EXPECT_NE(ran_on, std::thread::id());
  EXPECT_NE(ran_on, std::this_thread::get_id());
}

// With the one worker busy: a task waits (and a second one is refused,
// RESOURCE_EXHAUSTED, as max_waiting_tasks = 1 already wait); a waiting task
// whose deadline passes, or whose caller is gone, never runs; once the
// worker is free the waiting task runs.
TEST_F(RunTaskTest, WaitsBoundedAndGivesUp) {
  absl::Notification busy, release;
  std::thread blocker([&] {
    EXPECT_TRUE(jobs_->RunTask("blocker", [&] { busy.Notify(); release.WaitForNotification(); },
                               absl::InfiniteFuture())
                    .ok());
  });
  busy.WaitForNotification();

  bool late_ran = false;
  absl::Status late = jobs_->RunTask("late", [&] { late_ran = true; }, absl::Now());
  EXPECT_EQ(late.code(), absl::StatusCode::kDeadlineExceeded) << late;
  EXPECT_FALSE(late_ran);

  bool gone_ran = false;
  absl::Status gone = jobs_->RunTask("gone", [&] { gone_ran = true; }, absl::InfiniteFuture(),
                                     [] { return true; });
  EXPECT_EQ(gone.code(), absl::StatusCode::kCancelled) << gone;
  EXPECT_FALSE(gone_ran);

  absl::Notification waiting;
  bool waiter_ran = false;
  std::thread waiter([&] {
    EXPECT_TRUE(jobs_->RunTask("waiter", [&] { waiter_ran = true; }, absl::InfiniteFuture(),
                               [&] {
                                 if (!waiting.HasBeenNotified()) waiting.Notify();
                                 return false;
                               })
                    .ok());
  });
  waiting.WaitForNotification();  // polled: it is in the queue
  absl::Status full = jobs_->RunTask("full", [] {}, absl::InfiniteFuture());
  EXPECT_EQ(full.code(), absl::StatusCode::kResourceExhausted) << full;
  EXPECT_NE(full.message().find("full: 1 engine tasks already wait"), std::string::npos) << full;

  release.Notify();
  blocker.join();
  waiter.join();
  EXPECT_TRUE(waiter_ran);
}

}  // namespace
}  // namespace calib::server
