// The job pool's fairness rule. (The pool itself, with real jobs, is tested
// end to end in tests/calibration_e2e_test.cc.)
#include "server/calibration_jobs.h"

#include <gtest/gtest.h>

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
  const absl::Status s = o.Validate();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("workers = 0"), std::string::npos) << s;
}

}  // namespace
}  // namespace calib::server
