// The auth rules through the real calibd: no token, bad token, wrong role,
// another robot's data.
#include <sys/stat.h>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "tests/calibd_process.h"
#include "tests/test_data.h"

namespace calib::testing {
namespace {

using ::testing::HasSubstr;

class AuthMatrixTest : public ::testing::Test {
 protected:
  void SetUp() override {
    calibd_ = std::make_unique<CalibdProcess>(CalibdProcess::StartOrDie(TempDir("auth")));
    stub_ = calibd_->Stub();
    for (const char* id : {"hand-1", "hand-2"}) {
      grpc::ClientContext c;
      calibd_->Authorize(c);
      v1::CreateRobotRequest robot;
      robot.set_robot_id(id);
      robot.mutable_robot()->set_builtin_model("shadow_hand");
      v1::Robot out;
      ASSERT_TRUE(stub_->CreateRobot(&c, robot, &out).ok());
    }
    robot1_ = calibd_->CreateToken("robot", "hand-1");
    reader_ = calibd_->CreateToken("reader");
  }

  grpc::Status GetRobot(const std::string& token, const std::string& name) {
    grpc::ClientContext context;
    if (!token.empty()) CalibdProcess::AuthorizeWith(context, token);
    v1::GetRobotRequest request;
    request.set_name(name);
    v1::Robot robot;
    return stub_->GetRobot(&context, request, &robot);
  }

  grpc::Status CreateSession(const std::string& token, const std::string& robot,
                             const std::string& id) {
    grpc::ClientContext context;
    CalibdProcess::AuthorizeWith(context, token);
    v1::CreateSessionRequest request;
    request.set_parent("robots/" + robot);
    request.set_session_id(id);
    request.mutable_session()->set_kind(v1::Session::TRACKING);
    v1::Session out;
    return stub_->CreateSession(&context, request, &out);
  }

  std::unique_ptr<CalibdProcess> calibd_;
  std::unique_ptr<v1::CalibService::Stub> stub_;
  std::string robot1_, reader_;
};

TEST_F(AuthMatrixTest, MissingOrUnknownTokensAreUnauthenticated) {
  grpc::Status none = GetRobot("", "robots/hand-1");
  EXPECT_EQ(none.error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_THAT(none.error_message(), HasSubstr("authorization"));
  EXPECT_EQ(GetRobot("calib_0000", "robots/hand-1").error_code(),
            grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(GetRobot("not-a-token", "robots/hand-1").error_code(),
            grpc::StatusCode::UNAUTHENTICATED);
}

TEST_F(AuthMatrixTest, RobotTokensReachOnlyTheirRobot) {
  EXPECT_TRUE(GetRobot(robot1_, "robots/hand-1").ok());
  grpc::Status other = GetRobot(robot1_, "robots/hand-2");
  EXPECT_EQ(other.error_code(), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_THAT(other.error_message(), HasSubstr("robots/hand-2"));
  // Not even existence leaks: an unknown robot is also PERMISSION_DENIED.
  EXPECT_EQ(GetRobot(robot1_, "robots/ghost").error_code(), grpc::StatusCode::PERMISSION_DENIED);

  EXPECT_TRUE(CreateSession(robot1_, "hand-1", "s1").ok());
  EXPECT_EQ(CreateSession(robot1_, "hand-2", "s1").error_code(),
            grpc::StatusCode::PERMISSION_DENIED);

  // Uploads to another robot's session are refused and store nothing.
  ASSERT_TRUE(CreateSession(calibd_->admin_token(), "hand-2", "s2").ok());
  v1::SampleBatch batch = MakeBatch(BuiltinConfig(), {.seq = 0, .mocap_frames = 10});
  UploadOutcome upload =
      UploadBatches(*stub_, robot1_, "robots/hand-2/sessions/s2", {batch});
  EXPECT_EQ(upload.status.error_code(), grpc::StatusCode::PERMISSION_DENIED);
  upload = UploadBatches(*stub_, robot1_, "robots/hand-1/sessions/s1", {batch});
  EXPECT_TRUE(upload.status.ok()) << upload.status.error_message();

  // Robot tokens cannot create robots; listing shows only their own.
  grpc::ClientContext context;
  CalibdProcess::AuthorizeWith(context, robot1_);
  v1::CreateRobotRequest create;
  create.set_robot_id("hand-3");
  create.mutable_robot()->set_builtin_model("shadow_hand");
  v1::Robot out;
  EXPECT_EQ(stub_->CreateRobot(&context, create, &out).error_code(),
            grpc::StatusCode::PERMISSION_DENIED);
  grpc::ClientContext list_context;
  CalibdProcess::AuthorizeWith(list_context, robot1_);
  v1::ListRobotsResponse list;
  ASSERT_TRUE(stub_->ListRobots(&list_context, {}, &list).ok());
  ASSERT_EQ(list.robots_size(), 1);
  EXPECT_EQ(list.robots(0).name(), "robots/hand-1");
}

TEST_F(AuthMatrixTest, ReadersReadEverythingAndWriteNothing) {
  EXPECT_TRUE(GetRobot(reader_, "robots/hand-1").ok());
  EXPECT_TRUE(GetRobot(reader_, "robots/hand-2").ok());
  grpc::Status write = CreateSession(reader_, "hand-1", "s1");
  EXPECT_EQ(write.error_code(), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_THAT(write.error_message(), HasSubstr("reader"));
  grpc::ClientContext context;
  CalibdProcess::AuthorizeWith(context, reader_);
  v1::ListSessionsRequest list;
  list.set_parent("robots/hand-1");
  v1::ListSessionsResponse sessions;
  EXPECT_TRUE(stub_->ListSessions(&context, list, &sessions).ok());
  EXPECT_EQ(sessions.sessions_size(), 0);
}

// The calls added with imports and active calibrations follow the same rules.
TEST_F(AuthMatrixTest, ImportAndActiveCalibrationCallsFollowTheRoles) {
  ASSERT_TRUE(CreateSession(calibd_->admin_token(), "hand-2", "s1").ok());
  auto import = [&](const std::string& token, const std::string& session) {
    grpc::ClientContext context;
    if (!token.empty()) CalibdProcess::AuthorizeWith(context, token);
    v1::ImportMocapResponse response;
    auto writer = stub_->ImportMocap(&context, &response);
    v1::ImportMocapRequest header;
    header.set_session(session);
    header.set_format(v1::ImportMocapRequest::C3D);
    header.set_chunk("not a c3d file");
    writer->Write(header);
    writer->WritesDone();
    return writer->Finish();
  };
  EXPECT_EQ(import("", "robots/hand-2/sessions/s1").error_code(),
            grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(import(reader_, "robots/hand-2/sessions/s1").error_code(),
            grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_EQ(import(robot1_, "robots/hand-2/sessions/s1").error_code(),
            grpc::StatusCode::PERMISSION_DENIED);
  // The admin gets past auth to the file's own problem.
  EXPECT_EQ(import(calibd_->admin_token(), "robots/hand-2/sessions/s1").error_code(),
            grpc::StatusCode::INVALID_ARGUMENT);

  auto set_active = [&](const std::string& token, const std::string& robot) {
    grpc::ClientContext context;
    CalibdProcess::AuthorizeWith(context, token);
    v1::SetActiveCalibrationRequest request;
    request.set_robot(robot);  // to none: needs no calibration to exist
    v1::ActiveCalibrationChange change;
    return stub_->SetActiveCalibration(&context, request, &change);
  };
  EXPECT_EQ(set_active(reader_, "robots/hand-1").error_code(), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_EQ(set_active(robot1_, "robots/hand-2").error_code(), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_TRUE(set_active(robot1_, "robots/hand-1").ok());

  auto history = [&](const std::string& token, const std::string& robot) {
    grpc::ClientContext context;
    CalibdProcess::AuthorizeWith(context, token);
    v1::ListActiveCalibrationChangesRequest request;
    request.set_robot(robot);
    v1::ListActiveCalibrationChangesResponse response;
    return stub_->ListActiveCalibrationChanges(&context, request, &response);
  };
  EXPECT_TRUE(history(reader_, "robots/hand-2").ok());
  EXPECT_EQ(history(robot1_, "robots/hand-2").error_code(), grpc::StatusCode::PERMISSION_DENIED);

  auto compare = [&](const std::string& token, const std::string& a) {
    grpc::ClientContext context;
    CalibdProcess::AuthorizeWith(context, token);
    v1::CompareCalibrationsRequest request;
    request.set_a(a);
    request.set_b("robots/hand-1/calibrations/manual");
    v1::CompareCalibrationsResponse response;
    return stub_->CompareCalibrations(&context, request, &response);
  };
  EXPECT_TRUE(compare(reader_, "robots/hand-2/calibrations/manual").ok());
  EXPECT_EQ(compare(robot1_, "robots/hand-2/calibrations/manual").error_code(),
            grpc::StatusCode::PERMISSION_DENIED);

  grpc::ClientContext context;
  v1::ImportManualCalibrationRequest tables;
  tables.set_builtin_model("shadow_hand");
  tables.set_content("sr_calibrations: []");
  v1::ImportManualCalibrationResponse response;
  EXPECT_EQ(stub_->ImportManualCalibration(&context, tables, &response).error_code(),
            grpc::StatusCode::UNAUTHENTICATED);
}

// A token names its robot by id; deleting the robot must revoke it, or it
// would reach whatever robot is created next under that id.
TEST_F(AuthMatrixTest, RobotTokensDieWithTheirRobot) {
  const std::string robot2 = calibd_->CreateToken("robot", "hand-2");
  ASSERT_TRUE(GetRobot(robot1_, "robots/hand-1").ok());
  ASSERT_TRUE(CreateSession(robot1_, "hand-1", "s1").ok());
  {
    grpc::ClientContext context;
    calibd_->Authorize(context);
    v1::DeleteRobotRequest request;
    request.set_name("robots/hand-1");
    request.set_force(true);
    google::protobuf::Empty empty;
    grpc::Status status = stub_->DeleteRobot(&context, request, &empty);
    ASSERT_TRUE(status.ok()) << status.error_message();
  }
  {
    grpc::ClientContext context;
    calibd_->Authorize(context);
    v1::CreateRobotRequest robot;
    robot.set_robot_id("hand-1");
    robot.mutable_robot()->set_builtin_model("shadow_hand");
    v1::Robot out;
    ASSERT_TRUE(stub_->CreateRobot(&context, robot, &out).ok());
  }
  grpc::Status stale = GetRobot(robot1_, "robots/hand-1");
  EXPECT_EQ(stale.error_code(), grpc::StatusCode::UNAUTHENTICATED) << stale.error_message();
  EXPECT_EQ(CreateSession(robot1_, "hand-1", "s2").error_code(),
            grpc::StatusCode::UNAUTHENTICATED);
  // Other robots' tokens, and tokens made for the new robot, still work.
  EXPECT_TRUE(GetRobot(robot2, "robots/hand-2").ok());
  const std::string fresh = calibd_->CreateToken("robot", "hand-1");
  EXPECT_TRUE(GetRobot(fresh, "robots/hand-1").ok());
}

TEST_F(AuthMatrixTest, AdminTokenFileIsPrivate) {
  struct stat st;
  ASSERT_EQ(stat((calibd_->db_path() + ".admin-token").c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0600);
}

}  // namespace
}  // namespace calib::testing
