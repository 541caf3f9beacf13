// calibctl simulate end to end: files written as documented, and --upload
// through a real calibd, with the stored sessions matching what was written.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "tests/calibd_process.h"

namespace calib::testing {
namespace {

std::string Calibctl() {
  const char* path = std::getenv("CALIBCTL");
  return path ? path : "";
}

int CountLines(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  int n = 0;
  while (std::getline(in, line)) n += !line.empty() && line[0] != '#';
  return n;
}

TEST(SimulateE2eTest, WritesSessionsAndUploadsThem) {
  if (Calibctl().empty()) GTEST_SKIP() << "CALIBCTL not set: run through ctest";
  const std::string dir = TempDir("simulate");
  CalibdProcess calibd = CalibdProcess::StartOrDie(dir);
  const std::string out = dir + "/sim";
  std::string stdout_text;
  const int code =
      RunCommand({Calibctl(), "--server", "127.0.0.1:" + std::to_string(calibd.port()), "--token",
                  calibd.admin_token(), "simulate", "--out", out, "--seed", "5", "--duration-s",
                  "10", "--loop-duration-s", "4", "--loops", "th-ff,th-mf", "--upload", "sim-hand"},
                 &stdout_text);
  ASSERT_EQ(code, 0) << stdout_text;

  // The documented files, with a header line plus one row per frame/sample.
  for (const char* file :
       {"robot.json", "truth.json", "tracking.mocap.csv", "tracking.sensors.csv",
        "tracking.true_angles.csv", "loop-th-ff.mocap.csv", "loop-th-mf.sensors.csv"}) {
    EXPECT_TRUE(std::filesystem::exists(out + "/" + file)) << file;
  }
  const int mocap_rows = CountLines(out + "/tracking.mocap.csv") - 1;
  const int sensor_rows = CountLines(out + "/tracking.sensors.csv") - 1;
  EXPECT_NEAR(mocap_rows, 10 * 480, 2);
  EXPECT_NEAR(sensor_rows, 10 * 1000, 2);

  // The server holds the robot (with the jig tables) and three sealed sessions.
  auto stub = calibd.Stub();
  grpc::ClientContext list_context;
  calibd.Authorize(list_context);
  v1::ListSessionsRequest list;
  list.set_parent("robots/sim-hand");
  v1::ListSessionsResponse sessions;
  ASSERT_TRUE(stub->ListSessions(&list_context, list, &sessions).ok());
  ASSERT_EQ(sessions.sessions_size(), 3);
  for (const v1::Session& s : sessions.sessions()) {
    EXPECT_EQ(s.state(), v1::Session::SEALED) << s.name();
    if (s.name() == "robots/sim-hand/sessions/tracking") {
      EXPECT_EQ(s.kind(), v1::Session::TRACKING);
      EXPECT_EQ(s.stats().mocap().count(), mocap_rows);
      EXPECT_EQ(s.stats().sensors().count(), sensor_rows);
      EXPECT_NEAR(s.stats().mocap().effective_rate_hz(), 480, 1);
    } else {
      EXPECT_EQ(s.kind(), v1::Session::LOOP_CLOSURE);
      EXPECT_EQ(s.loop_fingertips(0), "th");
    }
  }
}

std::string ReadAll(const std::string& path) {
  std::ifstream in(path);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

TEST(SimulateE2eTest, ModelErrorFlagsReachTheTruth) {
  if (Calibctl().empty()) GTEST_SKIP() << "CALIBCTL not set: run through ctest";
  const std::string dir = TempDir("simulate-model-error");
  std::string stdout_text;
  const std::vector<std::string> base = {Calibctl(),          "simulate", "--seed",  "5",
                                         "--duration-s",      "2",        "--loops", "th-ff",
                                         "--loop-duration-s", "2"};
  std::vector<std::string> off = base;
  off.insert(off.end(), {"--out", dir + "/off"});
  ASSERT_EQ(RunCommand(off, &stdout_text), 0) << stdout_text;
  EXPECT_THAT(ReadAll(dir + "/off/truth.json"),
              ::testing::Not(::testing::HasSubstr("model_error")));

  // --model-error's reference sizes, with the anchor knob given explicitly.
  std::vector<std::string> on = base;
  on.insert(on.end(), {"--out", dir + "/on", "--model-error", "--joint-position-error-mm", "0.25"});
  ASSERT_EQ(RunCommand(on, &stdout_text), 0) << stdout_text;
  const std::string truth = ReadAll(dir + "/on/truth.json");
  EXPECT_THAT(truth, ::testing::HasSubstr("\"body_position_sigma_m\": 0.0003,"));
  EXPECT_THAT(truth, ::testing::HasSubstr("\"axis_tilt_sigma_deg\": 0.5,"));
  EXPECT_THAT(truth, ::testing::HasSubstr("\"joint_position_sigma_m\": 0.00025,"));
  EXPECT_THAT(truth, ::testing::HasSubstr("\"fingertip_position_sigma_m\": 0.0003"));
  // The config the user brings is the same; the markers are not.
  EXPECT_EQ(ReadAll(dir + "/on/robot.json"), ReadAll(dir + "/off/robot.json"));
  EXPECT_NE(ReadAll(dir + "/on/tracking.mocap.csv"), ReadAll(dir + "/off/tracking.mocap.csv"));
}

}  // namespace
}  // namespace calib::testing
