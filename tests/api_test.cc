// Robots and sessions through the real calibd and the generated stubs.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "tests/calibd_process.h"
#include "tests/test_data.h"

namespace calib::testing {
namespace {

using ::testing::HasSubstr;

class ApiTest : public ::testing::Test {
 protected:
  void SetUp() override {
    calibd_ = std::make_unique<CalibdProcess>(CalibdProcess::StartOrDie(TempDir("api")));
    stub_ = calibd_->Stub();
  }

  grpc::Status CreateRobot(const std::string& id, const v1::Robot& robot, v1::Robot* out,
                           const std::string& request_id = "") {
    grpc::ClientContext context;
    calibd_->Authorize(context);
    v1::CreateRobotRequest request;
    request.set_robot_id(id);
    *request.mutable_robot() = robot;
    request.set_request_id(request_id);
    return stub_->CreateRobot(&context, request, out);
  }

  v1::Robot Builtin() {
    v1::Robot robot;
    robot.set_builtin_model("shadow_hand");
    return robot;
  }

  grpc::Status CreateSession(const std::string& robot, const std::string& id,
                             const v1::Session& session, v1::Session* out) {
    grpc::ClientContext context;
    calibd_->Authorize(context);
    v1::CreateSessionRequest request;
    request.set_parent("robots/" + robot);
    request.set_session_id(id);
    *request.mutable_session() = session;
    return stub_->CreateSession(&context, request, out);
  }

  std::unique_ptr<CalibdProcess> calibd_;
  std::unique_ptr<v1::CalibService::Stub> stub_;
};

TEST_F(ApiTest, CreatesABuiltinRobotWithItsDefaultConfig) {
  v1::Robot robot;
  grpc::Status status = CreateRobot("hand-1", Builtin(), &robot);
  ASSERT_TRUE(status.ok()) << status.error_message();
  EXPECT_EQ(robot.name(), "robots/hand-1");
  EXPECT_EQ(robot.config().sensors_size(), 24);
  EXPECT_EQ(robot.config().markers_size(), BuiltinConfig().markers_size());
  EXPECT_GE(robot.model_summary().joints(), 24);
  EXPECT_GT(robot.create_time().seconds(), 0);

  grpc::ClientContext context;
  calibd_->Authorize(context);
  v1::GetRobotRequest get;
  get.set_name("robots/hand-1");
  v1::Robot fetched;
  ASSERT_TRUE(stub_->GetRobot(&context, get, &fetched).ok());
  EXPECT_EQ(fetched.SerializeAsString(), robot.SerializeAsString());
}

TEST_F(ApiTest, CreateIsIdempotentByRequestId) {
  v1::Robot first, again, clash;
  ASSERT_TRUE(CreateRobot("hand-1", Builtin(), &first, "req-1").ok());
  ASSERT_TRUE(CreateRobot("hand-1", Builtin(), &again, "req-1").ok());
  EXPECT_EQ(again.create_time().SerializeAsString(), first.create_time().SerializeAsString());
  grpc::Status status = CreateRobot("hand-1", Builtin(), &clash, "req-2");
  EXPECT_EQ(status.error_code(), grpc::StatusCode::ALREADY_EXISTS) << status.error_message();
  EXPECT_THAT(status.error_message(), HasSubstr("hand-1"));
}

TEST_F(ApiTest, ListsRobotsInPages) {
  for (const char* id : {"a-hand", "b-hand", "c-hand"}) {
    v1::Robot robot;
    ASSERT_TRUE(CreateRobot(id, Builtin(), &robot).ok());
  }
  std::vector<std::string> names;
  std::string token;
  int pages = 0;
  do {
    grpc::ClientContext context;
    calibd_->Authorize(context);
    v1::ListRobotsRequest request;
    request.set_page_size(2);
    request.set_page_token(token);
    v1::ListRobotsResponse response;
    ASSERT_TRUE(stub_->ListRobots(&context, request, &response).ok());
    for (const auto& r : response.robots()) names.push_back(r.name());
    token = response.next_page_token();
    ++pages;
  } while (!token.empty());
  EXPECT_EQ(pages, 2);
  EXPECT_THAT(names, ::testing::ElementsAre("robots/a-hand", "robots/b-hand", "robots/c-hand"));
}

TEST_F(ApiTest, RejectsBadRobotsNamingTheEntryAndStoresNothing) {
  struct Case {
    std::string what;
    std::function<void(v1::Robot&)> breakit;
    std::string fragment;
  };
  std::vector<Case> cases = {
      {"no model", [](v1::Robot& r) { r.clear_builtin_model(); }, "robot.model"},
      {"unknown builtin", [](v1::Robot& r) { r.set_builtin_model("no_such_hand"); },
       "no_such_hand"},
      {"path traversal", [](v1::Robot& r) { r.set_builtin_model("../etc"); }, "builtin_model"},
      {"bad mjcf", [](v1::Robot& r) { r.set_mjcf("<mujoco><worldbody><body></mujoco>"); },
       "robot.mjcf"},
      {"unknown joint",
       [](v1::Robot& r) { r.mutable_config()->mutable_sensors(3)->set_joint("FFJ9"); }, "FFJ9"},
      {"non-monotonic table",
       [](v1::Robot& r) {
         auto* table = r.mutable_config()->mutable_sensors(0)->mutable_manual_calibration();
         table->Mutable(1)->set_angle_deg(table->Get(0).angle_deg());
       },
       "sensors[0]"},
      {"empty table",
       [](v1::Robot& r) { r.mutable_config()->mutable_sensors(1)->clear_manual_calibration(); },
       "sensors[1]"},
      {"unknown body",
       [](v1::Robot& r) {
         for (auto& m : *r.mutable_config()->mutable_markers()) {
           if (!m.body().empty()) {
             m.set_body("nowhere");
             break;
           }
         }
       },
       "nowhere"},
      {"duplicate marker",
       [](v1::Robot& r) {
         r.mutable_config()->mutable_markers(1)->set_id(r.config().markers(0).id());
       },
       "markers[1]"},
  };
  // A document over calibd's MJCF caps (default 1000 bodies) is refused
  // before MuJoCo compiles it.
  std::string bodies = "<mujoco><worldbody>";
  for (int i = 0; i < 1001; ++i) bodies += "<body><geom size=\"0.01\"/></body>";
  bodies += "</worldbody></mujoco>";
  cases.push_back({"too many bodies", [&](v1::Robot& r) { r.set_mjcf(bodies); },
                   "robot.mjcf: MJCF has more than 1000 <body> elements; the limit is 1000 "
                   "(max_bodies)"});
  for (const Case& c : cases) {
    v1::Robot robot = Builtin();
    *robot.mutable_config() = BuiltinConfig();
    c.breakit(robot);
    v1::Robot out;
    grpc::Status status = CreateRobot("bad-hand", robot, &out);
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << c.what;
    EXPECT_THAT(status.error_message(), HasSubstr(c.fragment)) << c.what;
  }
  grpc::ClientContext context;
  calibd_->Authorize(context);
  v1::ListRobotsResponse list;
  ASSERT_TRUE(stub_->ListRobots(&context, {}, &list).ok());
  EXPECT_EQ(list.robots_size(), 0);
}

TEST_F(ApiTest, RejectsBadIdsAndNames) {
  v1::Robot out;
  grpc::Status status = CreateRobot("Hand_1", Builtin(), &out);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(status.error_message(), HasSubstr("robot_id"));
  grpc::ClientContext context;
  calibd_->Authorize(context);
  v1::GetRobotRequest get;
  get.set_name("hand-1");
  status = stub_->GetRobot(&context, get, &out);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(status.error_message(), HasSubstr("robots/{robot}"));
  grpc::ClientContext context2;
  calibd_->Authorize(context2);
  get.set_name("robots/ghost");
  EXPECT_EQ(stub_->GetRobot(&context2, get, &out).error_code(), grpc::StatusCode::NOT_FOUND);
}

// A huge id is echoed capped: whole, it would overflow gRPC's metadata limit
// and the client would see RESOURCE_EXHAUSTED instead of the error.
TEST_F(ApiTest, ErrorsEchoHugeIdsCapped) {
  const std::string huge(9000, 'h');
  v1::Robot out;
  grpc::Status status = CreateRobot(huge, Builtin(), &out);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << status.error_message();
  EXPECT_THAT(status.error_message(), HasSubstr("hhh\"... (9000 bytes) has 9000 characters"));
  EXPECT_LT(status.error_message().size(), 400u);
  grpc::ClientContext context;
  calibd_->Authorize(context);
  v1::GetRobotRequest get;
  get.set_name("robots/" + huge);
  status = stub_->GetRobot(&context, get, &out);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << status.error_message();
  EXPECT_LT(status.error_message().size(), 400u);
  // A unicode id: the echo keeps whole characters and names the first bad one.
  std::string unicode;
  for (int i = 0; i < 100; ++i) unicode += "\xc3\xa9";  // 'é'
  status = CreateRobot("a" + unicode, Builtin(), &out);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(status.error_message(),
              HasSubstr("\"a" + unicode.substr(0, 62) + "\"... (201 bytes)"));
}

TEST_F(ApiTest, SessionsCreateValidateSealAndDelete) {
  v1::Robot robot;
  ASSERT_TRUE(CreateRobot("hand-1", Builtin(), &robot).ok());
  v1::Session tracking, loop, out;
  tracking.set_kind(v1::Session::TRACKING);
  ASSERT_TRUE(CreateSession("hand-1", "track-1", tracking, &out).ok());
  EXPECT_EQ(out.name(), "robots/hand-1/sessions/track-1");
  EXPECT_EQ(out.state(), v1::Session::OPEN);
  EXPECT_EQ(out.stats().markers_size(), robot.config().markers_size());

  // Loop-closure sessions need two fingertips of this robot.
  loop.set_kind(v1::Session::LOOP_CLOSURE);
  grpc::Status status = CreateSession("hand-1", "loop-ff", loop, &out);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(status.error_message(), HasSubstr("loop_fingertips"));
  loop.add_loop_fingertips("th");
  loop.add_loop_fingertips("toe");
  status = CreateSession("hand-1", "loop-ff", loop, &out);
  EXPECT_THAT(status.error_message(), HasSubstr("\"toe\" is not a fingertip"));
  loop.set_loop_fingertips(1, "ff");
  ASSERT_TRUE(CreateSession("hand-1", "loop-ff", loop, &out).ok());

  v1::Session no_kind;
  status = CreateSession("hand-1", "s3", no_kind, &out);
  EXPECT_THAT(status.error_message(), HasSubstr("session.kind"));
  EXPECT_EQ(CreateSession("ghost", "s3", tracking, &out).error_code(),
            grpc::StatusCode::NOT_FOUND);

  grpc::ClientContext seal_context;
  calibd_->Authorize(seal_context);
  v1::SealSessionRequest seal;
  seal.set_name("robots/hand-1/sessions/track-1");
  ASSERT_TRUE(stub_->SealSession(&seal_context, seal, &out).ok());
  EXPECT_EQ(out.state(), v1::Session::SEALED);
  EXPECT_GT(out.seal_time().seconds(), 0);

  grpc::ClientContext list_context;
  calibd_->Authorize(list_context);
  v1::ListSessionsRequest list;
  list.set_parent("robots/hand-1");
  v1::ListSessionsResponse sessions;
  ASSERT_TRUE(stub_->ListSessions(&list_context, list, &sessions).ok());
  ASSERT_EQ(sessions.sessions_size(), 2);

  // A robot with sessions is only deleted with force.
  grpc::ClientContext del_context;
  calibd_->Authorize(del_context);
  v1::DeleteRobotRequest del;
  del.set_name("robots/hand-1");
  google::protobuf::Empty empty;
  EXPECT_EQ(stub_->DeleteRobot(&del_context, del, &empty).error_code(),
            grpc::StatusCode::FAILED_PRECONDITION);
  grpc::ClientContext force_context;
  calibd_->Authorize(force_context);
  del.set_force(true);
  EXPECT_TRUE(stub_->DeleteRobot(&force_context, del, &empty).ok());
}

}  // namespace
}  // namespace calib::testing
