// Calibrations end to end: the real calibd on loopback with a real SQLite
// file, sessions simulated and uploaded by the real calibctl, driven through
// the generated stubs. Accuracy is checked against the simulator's truth.
#include <gmock/gmock.h>
#include <google/protobuf/util/time_util.h>
#include <gtest/gtest.h>
#include <sys/times.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "calib/pipeline/stage_proto.h"
#include "tests/calibd_process.h"

namespace calib::testing {
namespace {

std::string Calibctl() {
  const char* path = std::getenv("CALIBCTL");
  return path ? path : "";
}

// Simulates a robot's sessions and uploads them (calibctl simulate
// --upload): robot `robot`, sessions tracking, loop-th-ff, loop-th-mf.
void SimulateAndUpload(const CalibdProcess& calibd, const std::string& robot, int seed,
                       double duration_s, const std::string& out) {
  std::string text;
  const int code =
      RunCommand({Calibctl(), "--server", "127.0.0.1:" + std::to_string(calibd.port()), "--token",
                  calibd.admin_token(), "simulate", "--out", out, "--seed", std::to_string(seed),
                  "--duration-s", std::to_string(duration_s), "--loop-duration-s", "10", "--loops",
                  "th-ff,th-mf", "--upload", robot},
                 &text);
  ASSERT_EQ(code, 0) << text;
}

v1::Calibration Create(v1::CalibService::Stub& stub, const CalibdProcess& calibd,
                       const std::string& robot, const std::string& id,
                       const std::vector<std::string>& sessions, grpc::Status* status = nullptr,
                       const std::string& token = "") {
  grpc::ClientContext context;
  token.empty() ? calibd.Authorize(context) : CalibdProcess::AuthorizeWith(context, token);
  v1::CreateCalibrationRequest request;
  request.set_parent("robots/" + robot);
  request.set_calibration_id(id);
  for (const std::string& s : sessions) {
    request.mutable_calibration()->add_sessions("robots/" + robot + "/sessions/" + s);
  }
  v1::Calibration out;
  grpc::Status s = stub.CreateCalibration(&context, request, &out);
  if (status != nullptr) {
    *status = s;
  } else {
    EXPECT_TRUE(s.ok()) << s.error_message();
  }
  return out;
}

// Watches until the calibration is terminal (or `until` state is reached);
// returns the last message and the states seen.
v1::Calibration Watch(v1::CalibService::Stub& stub, const CalibdProcess& calibd,
                      const std::string& name, std::vector<v1::CalibrationStage>* stages = nullptr,
                      v1::Calibration::State until = v1::Calibration::STATE_UNSPECIFIED,
                      v1::CalibrationStage until_stage = v1::CALIBRATION_STAGE_UNSPECIFIED) {
  grpc::ClientContext context;
  calibd.Authorize(context);
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::minutes(5));
  v1::WatchCalibrationRequest request;
  request.set_name(name);
  auto reader = stub.WatchCalibration(&context, request);
  v1::Calibration c, last;
  while (reader->Read(&c)) {
    last = c;
    if (stages != nullptr && (stages->empty() || stages->back() != c.current_stage())) {
      stages->push_back(c.current_stage());
    }
    if ((until != v1::Calibration::STATE_UNSPECIFIED && c.state() == until) ||
        (until_stage != v1::CALIBRATION_STAGE_UNSPECIFIED && c.current_stage() == until_stage)) {
      context.TryCancel();
      break;
    }
  }
  reader->Finish();
  return last;
}

v1::CalibrationResult Result(v1::CalibService::Stub& stub, const CalibdProcess& calibd,
                             const std::string& name) {
  grpc::ClientContext context;
  calibd.Authorize(context);
  v1::GetCalibrationResultRequest request;
  request.set_name(name);
  v1::CalibrationResult result;
  const grpc::Status s = stub.GetCalibrationResult(&context, request, &result);
  EXPECT_TRUE(s.ok()) << s.error_message();
  return result;
}

// RMS (deg) of the result's sampled curve against the simulator's true
// curve (truth.json), per joint.
std::map<std::string, double> ErrorsVsTruth(const v1::CalibrationResult& result,
                                            const std::string& truth_path) {
  std::ifstream in(truth_path);
  const nlohmann::json truth = nlohmann::json::parse(in);
  std::map<std::string, double> out;
  for (const auto& sensor : truth["sensors"]) {
    std::vector<std::pair<double, double>> table;
    for (const auto& p : sensor["true_curve_raw_deg"]) table.emplace_back(p[0], p[1]);
    std::sort(table.begin(), table.end());
    auto true_deg = [&](double raw) {
      auto it = std::lower_bound(table.begin(), table.end(), std::make_pair(raw, -1e300));
      if (it == table.begin()) return it->second;
      if (it == table.end()) return table.back().second;
      const auto& [r1, a1] = *it;
      const auto& [r0, a0] = *(it - 1);
      return a0 + (a1 - a0) * (raw - r0) / (r1 - r0);
    };
    for (const v1::JointResult& j : result.joints()) {
      if (j.joint() != sensor["joint"]) continue;
      double ss = 0;
      for (const v1::CalibrationPoint& p : j.curve_points()) {
        const double e = p.angle_deg() - true_deg(p.raw());
        ss += e * e;
      }
      out[j.joint()] = j.curve_points_size() ? std::sqrt(ss / j.curve_points_size()) : INFINITY;
    }
  }
  return out;
}

class CalibrationE2eTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (Calibctl().empty()) GTEST_SKIP() << "CALIBCTL not set: run through ctest";
  }
};

// A job on simulated sessions succeeds, reports its stages, and its per-joint
// errors against the truth are within the engine's bounds for a short
// session; its exports are served.
TEST_F(CalibrationE2eTest, SucceedsAndMatchesTruth) {
  const std::string dir = TempDir("cal-ok");
  CalibdProcess calibd = CalibdProcess::StartOrDie(dir);
  SimulateAndUpload(calibd, "hand", 7, 40, dir + "/sim");
  auto stub = calibd.Stub();
  const v1::Calibration created =
      Create(*stub, calibd, "hand", "first", {"tracking", "loop-th-ff", "loop-th-mf"});
  EXPECT_EQ(created.name(), "robots/hand/calibrations/first");
  EXPECT_EQ(created.state(), v1::Calibration::QUEUED);
  std::vector<v1::CalibrationStage> stages;
  const v1::Calibration done = Watch(*stub, calibd, created.name(), &stages);
  ASSERT_EQ(done.state(), v1::Calibration::SUCCEEDED) << done.error_message();
  // The watch sends the job's state as it changes; a stage that takes
  // milliseconds may be passed between two messages, so only the end is
  // certain here. Stages arrive in the order the job runs them, and the
  // result's stage times (below) list every one.
  ASSERT_FALSE(stages.empty());
  EXPECT_EQ(stages.back(), v1::STAGE_DONE);
  EXPECT_TRUE(std::is_sorted(stages.begin(), stages.end()));
  EXPECT_EQ(done.attempts(), 1);
  EXPECT_EQ(done.summary().joints_calibrated(), 24);
  EXPECT_LT(done.summary().loop_mean_new_m(), done.summary().loop_mean_manual_m());

  const v1::CalibrationResult result = Result(*stub, calibd, created.name());
  std::vector<v1::CalibrationStage> timed;
  for (const v1::StageTime& t : result.stage_times()) timed.push_back(t.stage());
  EXPECT_THAT(timed, ::testing::ElementsAre(v1::STAGE_TIME_ALIGNMENT, v1::STAGE_ALIGNMENT,
                                            v1::STAGE_CLOCK_OFFSET, v1::STAGE_SENSOR_FIT,
                                            v1::STAGE_REFINEMENT, v1::STAGE_LOOP_CLOSURE,
                                            v1::STAGE_UNCERTAINTY, v1::STAGE_VALIDATION));
  const std::map<std::string, double> errors = ErrorsVsTruth(result, dir + "/sim/truth.json");
  ASSERT_EQ(errors.size(), 24u);
  double worst = 0;
  for (const auto& [joint, e] : errors) {
    std::printf("%s %.3f deg\n", joint.c_str(), e);
    if (joint.rfind("WR", 0) != 0) worst = std::max(worst, e);
  }
  // The engine's short-session bound (calibrate_test: 0.5 deg on 60 s).
  EXPECT_LT(worst, 0.5);
  EXPECT_NEAR(result.clock_offset_s(), 0.008, 1e-3);
  EXPECT_TRUE(result.angles().empty()) << "angles only on request";

  grpc::ClientContext export_context;
  calibd.Authorize(export_context);
  v1::ExportCalibrationRequest export_request;
  export_request.set_name(created.name());
  export_request.set_format(v1::ExportCalibrationRequest::SHADOW_YAML);
  v1::ExportCalibrationResponse yaml;
  ASSERT_TRUE(stub->ExportCalibration(&export_context, export_request, &yaml).ok());
  EXPECT_LE(yaml.max_interpolation_error_deg(), 0.05);
  EXPECT_GE(yaml.max_table_points(), 2);
  EXPECT_NE(yaml.content().find("FFJ3"), std::string::npos);
  // A second export reads the joint limits from the cache instead of
  // compiling the model again: the same file.
  grpc::ClientContext again_context;
  calibd.Authorize(again_context);
  v1::ExportCalibrationResponse again;
  ASSERT_TRUE(stub->ExportCalibration(&again_context, export_request, &again).ok());
  EXPECT_EQ(again.content(), yaml.content());

  // The model-fidelity figures reach the wire, and the MJCF export is the
  // built-in hand's MJCF (corrected, or unchanged with a comment saying so).
  EXPECT_GT(result.model().nominal().bodies_size(), 0);
  grpc::ClientContext mjcf_context;
  calibd.Authorize(mjcf_context);
  export_request.set_format(v1::ExportCalibrationRequest::MJCF);
  v1::ExportCalibrationResponse mjcf;
  const grpc::Status mjcf_status = stub->ExportCalibration(&mjcf_context, export_request, &mjcf);
  ASSERT_TRUE(mjcf_status.ok()) << mjcf_status.error_message();
  EXPECT_EQ(mjcf.file_name(), "hand_corrected.xml");
  EXPECT_NE(mjcf.content().find("<mujoco model=\"shadow_hand\">"), std::string::npos);
  EXPECT_NE(mjcf.content().find(result.model().identification_ran()
                                    ? "Kinematic identification:"
                                    : "No kinematic identification ran"),
            std::string::npos);
}

// Cancel stops a running job within a few seconds, and the job ends
// CANCELLED. It is sent during "alignment", the longest stage.
TEST_F(CalibrationE2eTest, CancelStopsARunningJob) {
  const std::string dir = TempDir("cal-cancel");
  CalibdProcess calibd = CalibdProcess::StartOrDie(dir);
  SimulateAndUpload(calibd, "hand", 8, 40, dir + "/sim");
  auto stub = calibd.Stub();
  const v1::Calibration c = Create(*stub, calibd, "hand", "stopme", {"tracking"});
  const v1::Calibration running = Watch(*stub, calibd, c.name(), nullptr,
                                        v1::Calibration::STATE_UNSPECIFIED, v1::STAGE_ALIGNMENT);
  ASSERT_EQ(running.current_stage(), v1::STAGE_ALIGNMENT);
  const auto t0 = std::chrono::steady_clock::now();
  grpc::ClientContext context;
  calibd.Authorize(context);
  v1::CancelCalibrationRequest cancel;
  cancel.set_name(c.name());
  v1::Calibration after;
  ASSERT_TRUE(stub->CancelCalibration(&context, cancel, &after).ok());
  const v1::Calibration done = Watch(*stub, calibd, c.name());
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("cancel took %.2f s\n", seconds);
  EXPECT_EQ(done.state(), v1::Calibration::CANCELLED);
  // It stopped inside the stage it was cancelled in (alignment lasts ~8 s
  // and checks for a cancel every iteration) instead of running on; the
  // time is printed above, not asserted (bench/ measures speed).
  EXPECT_EQ(done.current_stage(), v1::STAGE_ALIGNMENT);
  EXPECT_LT(done.progress(), 0.5);
}

// Deleting a robot (with force) while its job runs stops the job promptly
// instead of letting it run to the end for nothing: on a 1-core budget,
// another robot's queued job starts sooner after the delete than that job's
// own (shorter) run takes, while the deleted job, in "alignment" at the
// delete, had most of its run left.
TEST_F(CalibrationE2eTest, DeletingTheRobotStopsItsRunningJob) {
  const std::string dir = TempDir("cal-delete");
  CalibdProcess calibd = CalibdProcess::StartOrDie(dir, {"--cores", "1"});
  SimulateAndUpload(calibd, "doomed", 11, 30, dir + "/sim-doomed");
  SimulateAndUpload(calibd, "other", 12, 10, dir + "/sim-other");
  auto stub = calibd.Stub();
  const v1::Calibration doomed = Create(*stub, calibd, "doomed", "c", {"tracking"});
  ASSERT_EQ(Watch(*stub, calibd, doomed.name(), nullptr, v1::Calibration::STATE_UNSPECIFIED,
                  v1::STAGE_ALIGNMENT)
                .current_stage(),
            v1::STAGE_ALIGNMENT);
  const v1::Calibration other = Create(*stub, calibd, "other", "c", {"tracking"});

  grpc::ClientContext context;
  calibd.Authorize(context);
  v1::DeleteRobotRequest request;
  request.set_name("robots/doomed");
  request.set_force(true);
  google::protobuf::Empty empty;
  ASSERT_TRUE(stub->DeleteRobot(&context, request, &empty).ok());
  const int64_t deleted_us = google::protobuf::util::TimeUtil::TimestampToMicroseconds(
      google::protobuf::util::TimeUtil::GetCurrentTime());

  const v1::Calibration started = Watch(*stub, calibd, other.name());
  ASSERT_TRUE(started.has_start_time());
  const double wait_s =
      (google::protobuf::util::TimeUtil::TimestampToMicroseconds(started.start_time()) -
       deleted_us) /
      1e6;
  // The control is measured in the same run: the other job's whole run, on a
  // session a third as long. Had the deleted job gone on, the wait would be
  // the rest of its run from "alignment", longer than that.
  const v1::Calibration done =
      Watch(*stub, calibd, other.name(), nullptr, v1::Calibration::SUCCEEDED);
  ASSERT_EQ(done.state(), v1::Calibration::SUCCEEDED);
  const double other_run_s =
      (google::protobuf::util::TimeUtil::TimestampToMicroseconds(done.finish_time()) -
       google::protobuf::util::TimeUtil::TimestampToMicroseconds(done.start_time())) /
      1e6;
  std::printf("the next job started %.2f s after the delete; its own run took %.2f s\n", wait_s,
              other_run_s);
  EXPECT_LT(wait_s, other_run_s);
}

// kill -9 while a job runs: after a restart the job runs again to
// completion (attempts 2), and a job that was still queued is not lost.
TEST_F(CalibrationE2eTest, RestartRerunsInterruptedJobs) {
  const std::string dir = TempDir("cal-restart");
  {
    CalibdProcess calibd = CalibdProcess::StartOrDie(dir, {"--cores", "1"});
    SimulateAndUpload(calibd, "hand", 9, 30, dir + "/sim");
    auto stub = calibd.Stub();
    const v1::Calibration a = Create(*stub, calibd, "hand", "a", {"tracking"});
    Create(*stub, calibd, "hand", "b", {"tracking"});
    ASSERT_EQ(Watch(*stub, calibd, a.name(), nullptr, v1::Calibration::RUNNING).state(),
              v1::Calibration::RUNNING);
    calibd.Kill();
  }
  CalibdProcess calibd = CalibdProcess::StartOrDie(dir, {"--cores", "1"});
  auto stub = calibd.Stub();
  const v1::Calibration a = Watch(*stub, calibd, "robots/hand/calibrations/a");
  const v1::Calibration b = Watch(*stub, calibd, "robots/hand/calibrations/b");
  EXPECT_EQ(a.state(), v1::Calibration::SUCCEEDED) << a.error_message();
  EXPECT_EQ(a.attempts(), 2);
  EXPECT_EQ(b.state(), v1::Calibration::SUCCEEDED) << b.error_message();
  EXPECT_EQ(b.attempts(), 1);
}

// A job that calibd dies under every time (here: kill -9 in "alignment", as
// a crash in the engine would) runs --max-job-attempts times, then ends
// FAILED naming the count and the stage, and calibd keeps serving: a poison
// job cannot crash-loop the server. A queued job behind it still runs. A
// SIGTERM restart before the crashes does not count.
TEST_F(CalibrationE2eTest, AJobInterruptedMaxAttemptsTimesFails) {
  const std::string dir = TempDir("cal-attempts");
  constexpr int kMaxAttempts = 2;
  const std::vector<std::string> flags = {"--cores", "1", "--max-job-attempts",
                                          std::to_string(kMaxAttempts)};
  const std::string name = "robots/hand/calibrations/poison";
  {
    // A graceful shutdown (SIGTERM) mid-job first: a planned restart gives
    // the attempt back, so it never counts towards the cap.
    CalibdProcess calibd = CalibdProcess::StartOrDie(dir, flags);
    auto stub = calibd.Stub();
    SimulateAndUpload(calibd, "hand", 10, 20, dir + "/sim");
    Create(*stub, calibd, "hand", "poison", {"tracking"});
    Create(*stub, calibd, "hand", "behind", {"tracking"});
    ASSERT_EQ(
        Watch(*stub, calibd, name, nullptr, v1::Calibration::STATE_UNSPECIFIED, v1::STAGE_ALIGNMENT)
            .attempts(),
        1);
    const int exit_status = calibd.Terminate();
    ASSERT_TRUE(WIFEXITED(exit_status) && WEXITSTATUS(exit_status) == 0) << exit_status;
  }
  for (int attempt = 1; attempt <= kMaxAttempts; ++attempt) {
    CalibdProcess calibd = CalibdProcess::StartOrDie(dir, flags);
    auto stub = calibd.Stub();
    const v1::Calibration running = Watch(*stub, calibd, name, nullptr,
                                          v1::Calibration::STATE_UNSPECIFIED, v1::STAGE_ALIGNMENT);
    ASSERT_EQ(running.current_stage(), v1::STAGE_ALIGNMENT) << "attempt " << attempt;
    ASSERT_EQ(running.attempts(), attempt);
    calibd.Kill();
  }
  CalibdProcess calibd = CalibdProcess::StartOrDie(dir, flags);
  auto stub = calibd.Stub();
  const v1::Calibration poison = Watch(*stub, calibd, name);
  EXPECT_EQ(poison.state(), v1::Calibration::FAILED);
  EXPECT_EQ(poison.attempts(), kMaxAttempts);
  EXPECT_EQ(poison.error_message(), "interrupted 2 times; last stage alignment");
  const v1::Calibration behind = Watch(*stub, calibd, "robots/hand/calibrations/behind");
  EXPECT_EQ(behind.state(), v1::Calibration::SUCCEEDED) << behind.error_message();
  EXPECT_EQ(behind.attempts(), 1);
}

// CPU time of a process (user + system), seconds.
double ProcessCpuSeconds(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/stat");
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::istringstream fields(text.substr(text.rfind(')') + 2));
  std::string f;
  double utime = 0, stime = 0;
  for (int i = 3; i <= 15 && fields >> f; ++i) {
    if (i == 14) utime = std::stod(f);
    if (i == 15) stime = std::stod(f);
  }
  return (utime + stime) / sysconf(_SC_CLK_TCK);
}

// Four jobs of four robots queued at once on a 1-core budget: they all
// succeed, never more than one runs at a time, and calibd's CPU time stays
// within the budget (CPU seconds / wall seconds, with slack for gRPC and
// SQLite threads).
TEST_F(CalibrationE2eTest, FourJobsStayWithinTheCoreBudget) {
  const std::string dir = TempDir("cal-budget");
  CalibdProcess calibd = CalibdProcess::StartOrDie(dir, {"--cores", "1"});
  for (int r = 0; r < 4; ++r) {
    SimulateAndUpload(calibd, "hand" + std::to_string(r), 20 + r, 10,
                      dir + "/sim" + std::to_string(r));
  }
  auto stub = calibd.Stub();
  const double cpu0 = ProcessCpuSeconds(calibd.pid());
  const auto t0 = std::chrono::steady_clock::now();
  for (int r = 0; r < 4; ++r) Create(*stub, calibd, "hand" + std::to_string(r), "c", {"tracking"});
  // Each job's own start and finish times say how many ran at once: sweep
  // them in time order, a finish before a start at the same instant.
  std::vector<std::pair<int64_t, int>> events;
  for (int r = 0; r < 4; ++r) {
    const v1::Calibration c =
        Watch(*stub, calibd, "robots/hand" + std::to_string(r) + "/calibrations/c");
    // Finished, as SUCCEEDED or FAILED (a cut watch would leave no finish time).
    ASSERT_TRUE(c.has_finish_time()) << v1::Calibration::State_Name(c.state());
    events.push_back(
        {google::protobuf::util::TimeUtil::TimestampToMicroseconds(c.start_time()), +1});
    events.push_back(
        {google::protobuf::util::TimeUtil::TimestampToMicroseconds(c.finish_time()), -1});
  }
  std::sort(events.begin(), events.end());
  int max_running = 0, running = 0;
  for (const auto& [time_us, change] : events)
    max_running = std::max(max_running, running += change);
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const double cpu = ProcessCpuSeconds(calibd.pid()) - cpu0;
  std::printf("4 jobs on 1 core: %.1f s wall, %.1f s CPU (%.2f cores), max %d running\n", wall, cpu,
              cpu / wall, max_running);
  EXPECT_EQ(max_running, 1);
  EXPECT_LT(cpu / wall, 1.3);
}

// One job alone on a 2-core budget leases the idle worker's slot for its
// parallel passes: calibd's CPU seconds over the job exceed its wall seconds
// clearly (ctest runs this one serially: job_cores_test, tests/CMakeLists.txt).
TEST_F(CalibrationE2eTest, LoneJobUsesMoreThanOneCore) {
  const std::string dir = TempDir("cal-cores");
  CalibdProcess calibd = CalibdProcess::StartOrDie(dir, {"--cores", "2"});
  SimulateAndUpload(calibd, "hand", 31, 60, dir + "/sim");
  auto stub = calibd.Stub();
  const double cpu0 = ProcessCpuSeconds(calibd.pid());
  const auto t0 = std::chrono::steady_clock::now();
  Create(*stub, calibd, "hand", "c", {"tracking"});
  const v1::Calibration c = Watch(*stub, calibd, "robots/hand/calibrations/c");
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const double cpu = ProcessCpuSeconds(calibd.pid()) - cpu0;
  std::printf("1 job on 2 cores: %.1f s wall, %.1f s CPU (%.2f cores)\n", wall, cpu, cpu / wall);
  ASSERT_EQ(c.state(), v1::Calibration::SUCCEEDED) << c.error_message();
  EXPECT_GT(cpu / wall, 1.15);
}

// Bad requests are refused with the right code and a message naming the
// field, and leave nothing behind; a job on too little data fails clearly.
TEST_F(CalibrationE2eTest, RefusesBadRequestsAndFailsClearly) {
  const std::string dir = TempDir("cal-bad");
  CalibdProcess calibd = CalibdProcess::StartOrDie(dir);
  SimulateAndUpload(calibd, "hand", 3, 0.05, dir + "/sim");  // 24 frames
  auto stub = calibd.Stub();
  grpc::Status s;
  Create(*stub, calibd, "hand", "x", {"loop-th-ff"}, &s);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(s.error_message(), ::testing::HasSubstr("TRACKING"));
  Create(*stub, calibd, "hand", "x", {"nope"}, &s);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND);
  Create(*stub, calibd, "hand", "Bad_Id", {"tracking"}, &s);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), ::testing::HasSubstr("calibration_id"));

  // Auth: a reader may not start one; a robot token only for its robot.
  const std::string reader = calibd.CreateToken("reader");
  Create(*stub, calibd, "hand", "x", {"tracking"}, &s, reader);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::PERMISSION_DENIED);
  const std::string other_robot = calibd.CreateToken("robot", "other");
  Create(*stub, calibd, "hand", "x", {"tracking"}, &s, other_robot);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::PERMISSION_DENIED);
  grpc::ClientContext list_context;
  calibd.Authorize(list_context);
  v1::ListCalibrationsRequest list;
  list.set_parent("robots/hand");
  v1::ListCalibrationsResponse listed;
  ASSERT_TRUE(stub->ListCalibrations(&list_context, list, &listed).ok());
  EXPECT_EQ(listed.calibrations_size(), 0) << "a refused request leaves nothing";

  // Too little data: queued fine, then FAILED with the engine's message.
  const v1::Calibration c = Create(*stub, calibd, "hand", "tiny", {"tracking"});
  const v1::Calibration done = Watch(*stub, calibd, c.name());
  EXPECT_EQ(done.state(), v1::Calibration::FAILED);
  EXPECT_EQ(done.error_code(), static_cast<int>(grpc::StatusCode::FAILED_PRECONDITION));
  EXPECT_THAT(done.error_message(), ::testing::HasSubstr("too few frames"));
  // It names the stage it failed in, first.
  EXPECT_EQ(done.error_message().rfind(
                absl::StrCat("in stage ", pipeline::StageProtoName(done.current_stage()), ": "), 0),
            0u)
      << done.error_message();
  grpc::ClientContext result_context;
  calibd.Authorize(result_context);
  v1::GetCalibrationResultRequest get;
  get.set_name(c.name());
  v1::CalibrationResult result;
  EXPECT_EQ(stub->GetCalibrationResult(&result_context, get, &result).error_code(),
            grpc::StatusCode::FAILED_PRECONDITION);
}

}  // namespace
}  // namespace calib::testing
