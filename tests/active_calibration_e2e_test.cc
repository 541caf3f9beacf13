// The robot's active calibration against the real calibd: it moves only when
// asked, only to a SUCCEEDED calibration of the robot and only by the admin
// or the robot's own token; `.../calibrations/active` exports it; every
// change is recorded with who, when, from, to and why, and the record
// survives a restart.
#include <cstdlib>
#include <string>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/calibd_process.h"

namespace calib::testing {
namespace {

using ::testing::HasSubstr;

std::string Calibctl() {
  const char* path = std::getenv("CALIBCTL");
  return path ? path : "";
}

class ActiveCalibrationE2eTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (Calibctl().empty()) GTEST_SKIP() << "CALIBCTL not set: run through ctest";
    dir_ = TempDir("active");
    calibd_ = std::make_unique<CalibdProcess>(CalibdProcess::StartOrDie(dir_));
    stub_ = calibd_->Stub();
    // A short simulated session is enough: the calibrations only have to
    // succeed.
    std::string text;
    ASSERT_EQ(RunCommand({Calibctl(), "--server", "127.0.0.1:" + std::to_string(calibd_->port()),
                          "--token", calibd_->admin_token(), "simulate", "--out", dir_ + "/sim",
                          "--seed", "41", "--duration-s", "10", "--loop-duration-s", "10",
                          "--loops", "th-ff", "--upload", "hand"},
                         &text),
              0)
        << text;
  }

  // Runs calibration `id` of "hand" to its end; returns its final state.
  v1::Calibration::State Calibrate(const std::string& id) {
    grpc::ClientContext context;
    calibd_->Authorize(context);
    v1::CreateCalibrationRequest request;
    request.set_parent("robots/hand");
    request.set_calibration_id(id);
    for (const char* s : {"tracking", "loop-th-ff"}) {
      request.mutable_calibration()->add_sessions(std::string("robots/hand/sessions/") + s);
    }
    v1::Calibration created;
    grpc::Status s = stub_->CreateCalibration(&context, request, &created);
    EXPECT_TRUE(s.ok()) << s.error_message();
    grpc::ClientContext watch_context;
    calibd_->Authorize(watch_context);
    v1::WatchCalibrationRequest watch;
    watch.set_name(created.name());
    auto reader = stub_->WatchCalibration(&watch_context, watch);
    v1::Calibration c, last;
    while (reader->Read(&c)) last = c;
    reader->Finish();
    return last.state();
  }

  grpc::Status SetActive(const std::string& calibration, const std::string& reason,
                         v1::ActiveCalibrationChange* change, const std::string& token = "") {
    grpc::ClientContext context;
    CalibdProcess::AuthorizeWith(context, token.empty() ? calibd_->admin_token() : token);
    v1::SetActiveCalibrationRequest request;
    request.set_robot("robots/hand");
    request.set_calibration(calibration);
    request.set_reason(reason);
    return stub_->SetActiveCalibration(&context, request, change);
  }

  v1::Robot Robot() {
    grpc::ClientContext context;
    calibd_->Authorize(context);
    v1::GetRobotRequest request;
    request.set_name("robots/hand");
    v1::Robot robot;
    EXPECT_TRUE(stub_->GetRobot(&context, request, &robot).ok());
    return robot;
  }

  grpc::Status Export(const std::string& name, std::string* content) {
    grpc::ClientContext context;
    calibd_->Authorize(context);
    v1::ExportCalibrationRequest request;
    request.set_name(name);
    request.set_format(v1::ExportCalibrationRequest::SHADOW_YAML);
    v1::ExportCalibrationResponse response;
    grpc::Status s = stub_->ExportCalibration(&context, request, &response);
    *content = response.content();
    return s;
  }

  std::vector<v1::ActiveCalibrationChange> History() {
    grpc::ClientContext context;
    calibd_->Authorize(context);
    v1::ListActiveCalibrationChangesRequest request;
    request.set_robot("robots/hand");
    v1::ListActiveCalibrationChangesResponse response;
    EXPECT_TRUE(stub_->ListActiveCalibrationChanges(&context, request, &response).ok());
    return {response.changes().begin(), response.changes().end()};
  }

  std::string dir_;
  std::unique_ptr<CalibdProcess> calibd_;
  std::unique_ptr<v1::CalibService::Stub> stub_;
};

TEST_F(ActiveCalibrationE2eTest, MovesOnlyWhenAskedAndKeepsItsHistory) {
  std::string content;
  grpc::Status s = Export("robots/hand/calibrations/active", &content);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(s.error_message(), HasSubstr("robots/hand has no active calibration"));

  ASSERT_EQ(Calibrate("c1"), v1::Calibration::SUCCEEDED);
  EXPECT_EQ(Robot().active_calibration(), "") << "a new calibration is not active by itself";

  // The robot's own token may choose its calibration.
  const std::string robot_token = calibd_->CreateToken("robot", "hand");
  v1::ActiveCalibrationChange change;
  s = SetActive("robots/hand/calibrations/c1", "first calibration", &change, robot_token);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(change.change_id(), 1);
  EXPECT_EQ(change.from_calibration(), "");
  EXPECT_EQ(change.to_calibration(), "robots/hand/calibrations/c1");
  EXPECT_THAT(change.principal(), HasSubstr("(robot)"));
  EXPECT_GT(change.time().seconds(), 0);
  EXPECT_TRUE(change.recorded());
  v1::ActiveCalibrationChange again;
  ASSERT_TRUE(SetActive("robots/hand/calibrations/c1", "twice", &again).ok());
  EXPECT_FALSE(again.recorded());
  EXPECT_EQ(again.change_id(), 1);
  EXPECT_EQ(again.reason(), "first calibration");
  v1::Robot robot = Robot();
  EXPECT_EQ(robot.active_calibration(), "robots/hand/calibrations/c1");
  EXPECT_EQ(robot.active_since().seconds(), change.time().seconds());

  // `active` names it wherever a calibration is read.
  std::string c1_yaml, active_yaml;
  ASSERT_TRUE(Export("robots/hand/calibrations/c1", &c1_yaml).ok());
  s = Export("robots/hand/calibrations/active", &active_yaml);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(active_yaml, c1_yaml);
  EXPECT_THAT(active_yaml, HasSubstr("robots/hand/calibrations/c1"));

  ASSERT_EQ(Calibrate("c2"), v1::Calibration::SUCCEEDED);
  EXPECT_EQ(Robot().active_calibration(), "robots/hand/calibrations/c1");
  // c2's provenance: it started from c1, on the robot's model snapshot.
  {
    grpc::ClientContext context;
    calibd_->Authorize(context);
    v1::GetCalibrationRequest request;
    request.set_name("robots/hand/calibrations/c2");
    v1::Calibration c2;
    ASSERT_TRUE(stub_->GetCalibration(&context, request, &c2).ok());
    EXPECT_EQ(c2.provenance().started_from(), "robots/hand/calibrations/c1");
    EXPECT_EQ(c2.provenance().model_sha256(), Robot().model_snapshot().sha256());
    EXPECT_FALSE(c2.provenance().model_sha256().empty());
    EXPECT_THAT(c2.provenance().software_version(), ::testing::StartsWith("calib "));
    EXPECT_THAT(c2.provenance().created_by(), HasSubstr("(admin)"));
  }

  // The same sessions give the same curves; against the jig tables the
  // simulated hand's sensors differ by degrees.
  {
    grpc::ClientContext context;
    calibd_->Authorize(context);
    v1::CompareCalibrationsRequest request;
    request.set_a("robots/hand/calibrations/active");
    request.set_b("robots/hand/calibrations/c2");
    v1::CompareCalibrationsResponse same;
    ASSERT_TRUE(stub_->CompareCalibrations(&context, request, &same).ok());
    EXPECT_EQ(same.a(), "robots/hand/calibrations/c1");
    EXPECT_EQ(same.joints_size(), 24);
    EXPECT_EQ(same.changed(), 0);
    EXPECT_EQ(same.unchanged() + same.not_comparable(), 24);
    EXPECT_GT(same.unchanged(), 20);
    grpc::ClientContext context2;
    calibd_->Authorize(context2);
    request.set_a("robots/hand/calibrations/manual");
    v1::CompareCalibrationsResponse vs_manual;
    ASSERT_TRUE(stub_->CompareCalibrations(&context2, request, &vs_manual).ok());
    EXPECT_GT(vs_manual.changed(), 12) << "the simulated jig tables are degrees off";
    grpc::ClientContext context3;
    calibd_->Authorize(context3);
    request.set_threshold_sigma(-1);
    v1::CompareCalibrationsResponse refused;
    grpc::Status bad = stub_->CompareCalibrations(&context3, request, &refused);
    EXPECT_EQ(bad.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_THAT(bad.error_message(), HasSubstr("threshold_sigma: -1"));
  }

  // calibctl's drift table over the two: the same curves, no change.
  {
    std::string out;
    ASSERT_EQ(RunCommand({Calibctl(), "--server", "127.0.0.1:" + std::to_string(calibd_->port()),
                          "--token", calibd_->admin_token(), "calibration", "drift", "hand"},
                         &out),
              0)
        << out;
    EXPECT_THAT(out, HasSubstr("robots/hand: 2 succeeded calibrations, oldest first"));
    EXPECT_THAT(out, HasSubstr("OLDEST->NEWEST"));
    EXPECT_THAT(out, ::testing::ContainsRegex("\nFFJ3 +0\\.00 \\(0\\.0\\) +0\\.00 \\(0\\.0\\)\n"));
  }

  // Refusals name the problem and record nothing.
  const std::string reader = calibd_->CreateToken("reader");
  EXPECT_EQ(SetActive("robots/hand/calibrations/c2", "", &change, reader).error_code(),
            grpc::StatusCode::PERMISSION_DENIED);
  s = SetActive("robots/hand/calibrations/nope", "", &change);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND) << s.error_message();
  s = SetActive("robots/other/calibrations/c2", "", &change);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("is not a calibration of robots/hand"));
  s = SetActive("robots/hand/calibrations/c2", std::string(1001, 'x'), &change);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("reason: 1001 characters"));
  EXPECT_EQ(History().size(), 1u);

  ASSERT_TRUE(SetActive("robots/hand/calibrations/c2", "FFJ3 repaired", &change).ok());
  ASSERT_TRUE(SetActive("robots/hand/calibrations/manual", "back to the jig", &change).ok());
  EXPECT_EQ(change.to_calibration(), "");
  EXPECT_EQ(Robot().active_calibration(), "");

  // The record survives a restart.
  ASSERT_EQ(calibd_->Terminate(), 0);
  calibd_ = std::make_unique<CalibdProcess>(CalibdProcess::StartOrDie(dir_));
  stub_ = calibd_->Stub();
  const std::vector<v1::ActiveCalibrationChange> history = History();
  ASSERT_EQ(history.size(), 3u);
  EXPECT_EQ(history[1].from_calibration(), "robots/hand/calibrations/c1");
  EXPECT_EQ(history[1].to_calibration(), "robots/hand/calibrations/c2");
  EXPECT_EQ(history[1].reason(), "FFJ3 repaired");
  EXPECT_THAT(history[1].principal(), HasSubstr("(admin)"));
  EXPECT_EQ(history[2].to_calibration(), "");
  EXPECT_EQ(Robot().active_calibration(), "");
}

TEST_F(ActiveCalibrationE2eTest, ReservedIdsAreRefused) {
  for (const char* id : {"active", "manual"}) {
    grpc::ClientContext context;
    calibd_->Authorize(context);
    v1::CreateCalibrationRequest request;
    request.set_parent("robots/hand");
    request.set_calibration_id(id);
    request.mutable_calibration()->add_sessions("robots/hand/sessions/tracking");
    v1::Calibration out;
    grpc::Status s = stub_->CreateCalibration(&context, request, &out);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << id;
    EXPECT_THAT(s.error_message(), HasSubstr("is reserved")) << id;
  }
}

}  // namespace
}  // namespace calib::testing
