// CalibctlFixture: a gtest fixture for running calibctl as a user does, the
// real binary ($CALIBCTL) against a real calibd ($CALIBD) started on loopback
// with a fresh SQLite database in a temporary directory.
//
// Each run gets a clean environment: HOME in the test directory (so no user
// config file is read), PATH=/usr/bin:/bin, $CALIB_MODELS_DIR when ctest set
// it, and no other CALIB_* variables but those the test passes. stdout and
// stderr are captured whole; the exit status is the process's (-1 when it
// died of a signal).
//
// Example:
//   class MyTest : public calib::testing::CalibctlFixture {};
//   TEST_F(MyTest, ListsNoRobots) {
//     calib::testing::CommandRun run = Admin({"robot", "list"});
//     EXPECT_EQ(run.exit_code, 0) << run.err;
//   }
#ifndef CALIB_TESTS_CALIBCTL_FIXTURE_H_
#define CALIB_TESTS_CALIBCTL_FIXTURE_H_

#include <gtest/gtest.h>

#include <memory>
#include <string>
#include <vector>

#include "tests/calibd_process.h"

namespace calib::testing {

struct CommandRun {
  int exit_code = -1;
  std::string out;
  std::string err;
};

// The file's contents; empty when it cannot be read.
std::string ReadWholeFile(const std::string& path);

// Runs argv[0] (a path) with exactly `env` as its environment; the captured
// output passes through files in `scratch_dir`.
CommandRun RunCaptured(std::vector<std::string> argv, std::vector<std::string> env,
                       const std::string& scratch_dir);

class CalibctlFixture : public ::testing::Test {
 protected:
  // Skips the test when ctest did not set $CALIBCTL and $CALIBD.
  void SetUp() override;

  // calibctl with `args` only: no server or token flags.
  CommandRun Calibctl(std::vector<std::string> args, std::vector<std::string> env = {});
  // calibctl as the admin of this calibd (--server and --token-file first).
  CommandRun Admin(std::vector<std::string> args);

  std::string calibctl_, dir_, server_, token_file_;
  std::unique_ptr<CalibdProcess> calibd_;
};

}  // namespace calib::testing

#endif  // CALIB_TESTS_CALIBCTL_FIXTURE_H_
