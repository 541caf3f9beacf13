// Uploads through the real calibd: acks, duplicates, resume, bad input, stats.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "tests/calibd_process.h"
#include "tests/test_data.h"

namespace calib::testing {
namespace {

using ::testing::HasSubstr;

constexpr char kSession[] = "robots/hand-1/sessions/s1";

class UploadTest : public ::testing::Test {
 protected:
  void SetUp() override {
    calibd_ = std::make_unique<CalibdProcess>(CalibdProcess::StartOrDie(
        TempDir("upload"), {"--max-batch-bytes", std::to_string(2 << 20)}));
    stub_ = calibd_->Stub();
    config_ = BuiltinConfig();
    grpc::ClientContext c1;
    calibd_->Authorize(c1);
    v1::CreateRobotRequest robot;
    robot.set_robot_id("hand-1");
    robot.mutable_robot()->set_builtin_model("shadow_hand");
    v1::Robot created;
    ASSERT_TRUE(stub_->CreateRobot(&c1, robot, &created).ok());
    ASSERT_TRUE(CreateTrackingSession("s1").ok());
  }

  // A TRACKING session `id` of hand-1.
  grpc::Status CreateTrackingSession(const std::string& id) {
    grpc::ClientContext context;
    calibd_->Authorize(context);
    v1::CreateSessionRequest create;
    create.set_parent("robots/hand-1");
    create.set_session_id(id);
    create.mutable_session()->set_kind(v1::Session::TRACKING);
    v1::Session out;
    return stub_->CreateSession(&context, create, &out);
  }

  std::vector<v1::SampleBatch> Batches(int first, int count, uint32_t seed = 1) {
    std::vector<v1::SampleBatch> batches;
    for (int i = first; i < first + count; ++i) {
      batches.push_back(MakeBatch(config_, {.seq = i, .mocap_frames = 100,
                                            .sensor_samples = 200, .seed = seed}));
    }
    return batches;
  }

  UploadOutcome Upload(const std::vector<v1::SampleBatch>& batches) {
    return UploadBatches(*stub_, calibd_->admin_token(), kSession, batches);
  }

  v1::UploadStatus Status() { return GetUploadStatus(*stub_, calibd_->admin_token(), kSession); }

  std::vector<v1::SampleBatch> ReadBack() {
    return ReadAllBatches(*stub_, calibd_->admin_token(), kSession);
  }

  // A bad batch in the middle: earlier batches stored, it and later ones not.
  void ExpectRejected(v1::SampleBatch bad, grpc::StatusCode code, const std::string& fragment) {
    std::vector<v1::SampleBatch> batches = Batches(Status().next_seq(), 3);
    bad.set_seq(batches[1].seq());
    batches[1] = bad;
    const int64_t before = Status().next_seq();
    UploadOutcome outcome = Upload(batches);
    EXPECT_EQ(outcome.status.error_code(), code) << outcome.status.error_message();
    EXPECT_THAT(outcome.status.error_message(), HasSubstr(fragment));
    EXPECT_EQ(Status().next_seq(), before + 1) << "only the batch before the bad one is stored";
    EXPECT_EQ(outcome.acks.size(), 1u);
  }

  std::unique_ptr<CalibdProcess> calibd_;
  std::unique_ptr<v1::CalibService::Stub> stub_;
  v1::RobotConfig config_;
};

TEST_F(UploadTest, AcksEveryBatchAndReadsBackIdentically) {
  std::vector<v1::SampleBatch> batches = Batches(0, 12);
  UploadOutcome outcome = Upload(batches);
  ASSERT_TRUE(outcome.status.ok()) << outcome.status.error_message();
  ASSERT_EQ(outcome.acks.size(), 12u);
  for (int i = 0; i < 12; ++i) {
    EXPECT_EQ(outcome.acks[i].seq(), i);
    EXPECT_FALSE(outcome.acks[i].duplicate());
  }
  EXPECT_EQ(outcome.acks.back().mocap_frames(), 1200);
  EXPECT_EQ(outcome.acks.back().sensor_samples(), 2400);
  std::vector<v1::SampleBatch> back = ReadBack();
  ASSERT_EQ(back.size(), batches.size());
  for (size_t i = 0; i < back.size(); ++i) {
    EXPECT_EQ(back[i].SerializeAsString(), batches[i].SerializeAsString()) << i;
  }
}

TEST_F(UploadTest, EachAckArrivesWithoutTheClientSendingMore) {
  // A client that waits for every ack before sending the next batch (window
  // 1) must not stall: acks follow commits, not reads.
  grpc::ClientContext context;
  calibd_->Authorize(context);
  auto stream = stub_->UploadSamples(&context);
  std::vector<v1::SampleBatch> batches = Batches(0, 4);
  for (size_t i = 0; i < batches.size(); ++i) {
    v1::UploadSamplesRequest request;
    if (i == 0) request.set_session(kSession);
    *request.mutable_batch() = batches[i];
    ASSERT_TRUE(stream->Write(request));
    v1::UploadSamplesResponse ack;
    ASSERT_TRUE(stream->Read(&ack));
    EXPECT_EQ(ack.seq(), static_cast<int64_t>(i));
  }
  stream->WritesDone();
  EXPECT_TRUE(stream->Finish().ok());
}

TEST_F(UploadTest, ResendingStoredBatchesIsANoOpAndResumeContinues) {
  ASSERT_TRUE(Upload(Batches(0, 5)).status.ok());
  // The client "lost" its acks and starts over from 2: 2..4 are duplicates.
  UploadOutcome again = Upload(Batches(2, 6));
  ASSERT_TRUE(again.status.ok()) << again.status.error_message();
  ASSERT_EQ(again.acks.size(), 6u);
  EXPECT_TRUE(again.acks[0].duplicate());
  EXPECT_TRUE(again.acks[2].duplicate());
  EXPECT_FALSE(again.acks[3].duplicate());
  v1::UploadStatus status = Status();
  EXPECT_EQ(status.next_seq(), 8);
  EXPECT_EQ(status.mocap_frames(), 800);
  EXPECT_EQ(ReadBack().size(), 8u);
}

TEST_F(UploadTest, ASeqStoredWithOtherContentIsAClash) {
  ASSERT_TRUE(Upload(Batches(0, 2)).status.ok());
  UploadOutcome clash = Upload(Batches(1, 1, /*seed=*/9));
  EXPECT_EQ(clash.status.error_code(), grpc::StatusCode::ALREADY_EXISTS);
  EXPECT_THAT(clash.status.error_message(), HasSubstr("1"));
  EXPECT_EQ(Status().next_seq(), 2);
}

TEST_F(UploadTest, GapsAreRefused) {
  UploadOutcome gap = Upload(Batches(3, 1));
  EXPECT_EQ(gap.status.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(gap.status.error_message(), HasSubstr("0"));
  EXPECT_EQ(Status().next_seq(), 0);
}

// Uploads are pipelined (a batch is queued before the previous one's commit
// is known), yet nothing behind a refused batch may be stored: every stored
// batch was acked. Each case is a sequence a confused client might send.
TEST_F(UploadTest, NothingBehindARefusedBatchIsStored) {
  struct Case {
    const char* name;
    std::vector<v1::SampleBatch> batches;
    grpc::StatusCode code;
    int acks;  // = batches stored
  };
  std::vector<v1::SampleBatch> zero_then_clash = Batches(0, 1);
  zero_then_clash.push_back(Batches(0, 1, /*seed=*/9)[0]);
  zero_then_clash.push_back(Batches(1, 1)[0]);
  std::vector<v1::SampleBatch> one_then_zero = Batches(1, 1);
  one_then_zero.push_back(Batches(0, 1)[0]);
  std::vector<v1::SampleBatch> zero_two_one = Batches(0, 1);
  zero_two_one.push_back(Batches(2, 1)[0]);
  zero_two_one.push_back(Batches(1, 1)[0]);
  const std::vector<Case> cases = {
      {"[1, 0]", one_then_zero, grpc::StatusCode::FAILED_PRECONDITION, 0},
      {"[0, 2, 1]", zero_two_one, grpc::StatusCode::FAILED_PRECONDITION, 1},
      {"[0, 0', 1]", zero_then_clash, grpc::StatusCode::ALREADY_EXISTS, 1},
  };
  int session = 0;
  for (const Case& c : cases) {
    // A fresh session per case.
    const std::string id = absl::StrCat("seq", session++);
    ASSERT_TRUE(CreateTrackingSession(id).ok());
    const std::string name = "robots/hand-1/sessions/" + id;
    UploadOutcome outcome = UploadBatches(*stub_, calibd_->admin_token(), name, c.batches);
    EXPECT_EQ(outcome.status.error_code(), c.code) << c.name << ": " << outcome.status.error_message();
    EXPECT_EQ(static_cast<int>(outcome.acks.size()), c.acks) << c.name;
    grpc::ClientContext status_context;
    calibd_->Authorize(status_context);
    v1::GetUploadStatusRequest request;
    request.set_session(name);
    v1::UploadStatus status;
    const grpc::Status got = stub_->GetUploadStatus(&status_context, request, &status);
    ASSERT_TRUE(got.ok()) << c.name << ": " << got.error_message();
    EXPECT_EQ(status.next_seq(), c.acks) << c.name << ": stored batches must equal acked ones";
  }
}

// A commit refused while the stream's next read is already in flight
// ([1, 0, 0, ...] to an empty session: seq 1 is refused at commit, after
// the read of the next batch started) ends the stream with that read
// pending. Its batch must be dropped, not ingested: once calibd aborted on
// the freed reactor in about 1 of 10 such streams. Many streams in a row,
// then the server must still answer.
TEST_F(UploadTest, RefusalWithAReadInFlightDoesNotTakeTheServerDown) {
  std::vector<v1::SampleBatch> refused_first = Batches(1, 1);
  for (int i = 0; i < 6; ++i) refused_first.push_back(Batches(0, 1, /*seed=*/i)[0]);
  for (int round = 0; round < 60; ++round) {
    const std::string id = absl::StrCat("race", round);
    const grpc::Status created = CreateTrackingSession(id);
    ASSERT_TRUE(created.ok()) << "round " << round << ": " << created.error_message();
    const UploadOutcome outcome =
        UploadBatches(*stub_, calibd_->admin_token(), "robots/hand-1/sessions/" + id,
                      refused_first);
    ASSERT_EQ(outcome.status.error_code(), grpc::StatusCode::FAILED_PRECONDITION)
        << "round " << round << ": " << outcome.status.error_message();
    EXPECT_TRUE(outcome.acks.empty()) << "round " << round;
  }
}

TEST_F(UploadTest, BadBatchesAreRefusedNamingBatchIndexAndField) {
  v1::SampleBatch bad = Batches(0, 1)[0];
  bad.mutable_mocap()->set_positions_m(4, NAN);
  bad.mutable_mocap()->set_visible(1, true);
  ExpectRejected(bad, grpc::StatusCode::INVALID_ARGUMENT, "mocap.positions_m[4]");

  bad = Batches(0, 1)[0];
  bad.mutable_mocap()->set_timestamps_s(10, bad.mocap().timestamps_s(9) - 0.5);
  ExpectRejected(bad, grpc::StatusCode::INVALID_ARGUMENT, "mocap.timestamps_s[10]");

  bad = Batches(0, 1)[0];
  bad.mutable_mocap()->set_marker_ids(0, "stray-led");
  ExpectRejected(bad, grpc::StatusCode::INVALID_ARGUMENT, "unknown marker id");

  bad = Batches(0, 1)[0];
  bad.mutable_sensors()->set_joints(2, "XXJ9");
  ExpectRejected(bad, grpc::StatusCode::INVALID_ARGUMENT, "sensors.joints[2] = \"XXJ9\"");

  bad = Batches(0, 1)[0];
  bad.mutable_sensors()->mutable_raw()->RemoveLast();
  ExpectRejected(bad, grpc::StatusCode::INVALID_ARGUMENT, "sensors.raw has");

  bad = Batches(0, 1)[0];
  bad.mutable_sensors()->set_raw(7, INFINITY);
  ExpectRejected(bad, grpc::StatusCode::INVALID_ARGUMENT, "sensors.raw[7]");
}

// The robot config's upload bounds, here the documented defaults (the
// built-in config declares none): 12-bit raw counts, a 10 m workspace, clocks
// within -60..86400 s.
TEST_F(UploadTest, ValuesOutsideTheConfigsBoundsAreRefusedNamingTheBound) {
  v1::SampleBatch bad = Batches(0, 1)[0];
  bad.mutable_sensors()->set_raw(7, 3e38f);
  ExpectRejected(bad, grpc::StatusCode::INVALID_ARGUMENT,
                 "sensors.raw[7] (sample 0, joint \"" + config_.sensors(7).joint() +
                     "\") is 3e+38; outside the sensor's raw range 0..4095");

  bad = Batches(0, 1)[0];
  bad.mutable_mocap()->set_visible(1, true);
  bad.mutable_mocap()->set_positions_m(4, 1e30f);
  ExpectRejected(bad, grpc::StatusCode::INVALID_ARGUMENT,
                 "mocap.positions_m[3..5] (frame 0, marker \"" + config_.markers(1).id() +
                     "\")");

  bad = Batches(0, 1)[0];
  const int last = bad.sensors().timestamps_s_size() - 1;
  bad.mutable_sensors()->set_timestamps_s(last, 1e6);
  ExpectRejected(bad, grpc::StatusCode::INVALID_ARGUMENT,
                 absl::StrCat("sensors.timestamps_s[", last,
                              "] is 1000000.000000 s; outside the clock bounds -60..86400 s"));
}

// A robot that declares its own bounds is held to them instead.
TEST_F(UploadTest, ARobotsDeclaredBoundsReplaceTheDefaults) {
  v1::RobotConfig config = config_;
  config.mutable_sensors(7)->mutable_raw_range()->set_max(65535);
  config.mutable_mocap_workspace()->set_radius_m(1);
  {
    grpc::ClientContext context;
    calibd_->Authorize(context);
    v1::CreateRobotRequest robot;
    robot.set_robot_id("hand-2");
    robot.mutable_robot()->set_builtin_model("shadow_hand");
    *robot.mutable_robot()->mutable_config() = config;
    v1::Robot created;
    grpc::Status status = stub_->CreateRobot(&context, robot, &created);
    ASSERT_TRUE(status.ok()) << status.error_message();
    grpc::ClientContext c2;
    calibd_->Authorize(c2);
    v1::CreateSessionRequest session;
    session.set_parent("robots/hand-2");
    session.set_session_id("s1");
    session.mutable_session()->set_kind(v1::Session::TRACKING);
    v1::Session out;
    ASSERT_TRUE(stub_->CreateSession(&c2, session, &out).ok());
  }
  // Markers sit up to 0.1 m * 24 per axis from the origin: outside 1 m.
  v1::SampleBatch batch = Batches(0, 1)[0];
  UploadOutcome outcome =
      UploadBatches(*stub_, calibd_->admin_token(), "robots/hand-2/sessions/s1", {batch});
  EXPECT_EQ(outcome.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(outcome.status.error_message(), HasSubstr("outside the workspace radius 1 m"));

  for (float& p : *batch.mutable_mocap()->mutable_positions_m()) p *= 0.01f;
  batch.mutable_sensors()->set_raw(7, 60000);
  outcome = UploadBatches(*stub_, calibd_->admin_token(), "robots/hand-2/sessions/s1", {batch});
  EXPECT_TRUE(outcome.status.ok()) << outcome.status.error_message();
  batch.set_seq(1);
  batch.mutable_sensors()->set_raw(8, 60000);  // joint 8 keeps 0..4095
  for (double& t : *batch.mutable_mocap()->mutable_timestamps_s()) t += 1;
  for (double& t : *batch.mutable_sensors()->mutable_timestamps_s()) t += 1;
  outcome = UploadBatches(*stub_, calibd_->admin_token(), "robots/hand-2/sessions/s1", {batch});
  EXPECT_THAT(outcome.status.error_message(),
              HasSubstr("sensors.raw[8] (sample 0, joint \"" + config.sensors(8).joint() +
                        "\") is 60000; outside the sensor's raw range 0..4095"));
}

TEST_F(UploadTest, RobotCreateRefusesMalformedBounds) {
  v1::RobotConfig config = config_;
  config.mutable_sensors(3)->mutable_raw_range()->set_min(10);
  config.mutable_mocap_workspace()->set_radius_m(-2);
  config.mutable_timestamp_bounds()->set_min_s(5);
  // Not a bound, but the same round trip: a marker on an extension's tip has
  // no body of its own.
  ASSERT_FALSE(config.markers(5).extension().empty());
  config.mutable_markers(5)->set_body("ffdistal");
  grpc::ClientContext context;
  calibd_->Authorize(context);
  v1::CreateRobotRequest robot;
  robot.set_robot_id("hand-3");
  robot.mutable_robot()->set_builtin_model("shadow_hand");
  *robot.mutable_robot()->mutable_config() = config;
  v1::Robot created;
  grpc::Status status = stub_->CreateRobot(&context, robot, &created);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(status.error_message(), HasSubstr("config.sensors[3] (joint \"" +
                                                config.sensors(3).joint() +
                                                "\").raw_range: min 10, max 0"));
  EXPECT_THAT(status.error_message(), HasSubstr("config.mocap_workspace: radius_m is -2"));
  EXPECT_THAT(status.error_message(), HasSubstr("config.timestamp_bounds: min_s 5, max_s 0"));
  EXPECT_THAT(status.error_message(),
              HasSubstr("config.markers[5] (id \"" + config.markers(5).id() +
                        "\"): sets both body and extension"));
}

TEST_F(UploadTest, TimestampsGoingBackwardsAcrossBatchesAreRefused) {
  ASSERT_TRUE(Upload(Batches(0, 2)).status.ok());
  v1::SampleBatch bad = Batches(0, 1)[0];  // timestamps of batch 0 again
  bad.set_seq(2);
  UploadOutcome outcome = Upload({bad});
  EXPECT_EQ(outcome.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(outcome.status.error_message(), HasSubstr("mocap"));
  EXPECT_EQ(Status().next_seq(), 2);
}

TEST_F(UploadTest, OversizedBatchIsResourceExhaustedWithTheLimit) {
  v1::SampleBatch big =
      MakeBatch(config_, {.seq = 0, .mocap_frames = 4000, .sensor_samples = 8000});
  UploadOutcome outcome = Upload({big});
  EXPECT_EQ(outcome.status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(outcome.status.error_message(), HasSubstr(std::to_string(2 << 20)));
  EXPECT_EQ(Status().next_seq(), 0);
}

TEST_F(UploadTest, SealedSessionsRefuseUploads) {
  ASSERT_TRUE(Upload(Batches(0, 1)).status.ok());
  grpc::ClientContext context;
  calibd_->Authorize(context);
  v1::SealSessionRequest seal;
  seal.set_name(kSession);
  v1::Session sealed;
  ASSERT_TRUE(stub_->SealSession(&context, seal, &sealed).ok());
  UploadOutcome outcome = Upload(Batches(1, 1));
  EXPECT_EQ(outcome.status.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(outcome.status.error_message(), HasSubstr("sealed"));
  EXPECT_EQ(Status().next_seq(), 1);
}

TEST_F(UploadTest, SessionStatsDescribeTheSamples) {
  std::vector<v1::SampleBatch> batches = Batches(0, 4);
  ASSERT_TRUE(Upload(batches).status.ok());
  grpc::ClientContext context;
  calibd_->Authorize(context);
  v1::GetSessionRequest get;
  get.set_name(kSession);
  v1::Session session;
  ASSERT_TRUE(stub_->GetSession(&context, get, &session).ok());
  const v1::SessionStats& stats = session.stats();
  EXPECT_EQ(stats.batches(), 4);
  EXPECT_EQ(stats.mocap().count(), 400);
  EXPECT_NEAR(stats.mocap().effective_rate_hz(), 480, 1e-6);
  EXPECT_NEAR(stats.sensors().effective_rate_hz(), 1000, 1e-6);
  EXPECT_NEAR(stats.mocap().span_s(), 399 / 480.0, 1e-9);
  ASSERT_EQ(stats.markers_size(), config_.markers_size());
  // Visibility counted independently from the uploaded batches.
  const int markers = config_.markers_size();
  for (int m = 0; m < markers; ++m) {
    int64_t visible = 0;
    for (const auto& b : batches) {
      for (int f = 0; f < b.mocap().timestamps_s_size(); ++f) visible += b.mocap().visible(f * markers + m);
    }
    EXPECT_EQ(stats.markers(m).visible_frames(), visible) << m;
  }
  ASSERT_EQ(stats.joints_size(), config_.sensors_size());
  float lo = 1e9, hi = -1e9;
  for (const auto& b : batches) {
    for (int s = 0; s < b.sensors().timestamps_s_size(); ++s) {
      lo = std::min(lo, b.sensors().raw(s * config_.sensors_size()));
      hi = std::max(hi, b.sensors().raw(s * config_.sensors_size()));
    }
  }
  EXPECT_EQ(stats.joints(0).min_raw(), lo);
  EXPECT_EQ(stats.joints(0).max_raw(), hi);
}

TEST_F(UploadTest, TheFirstRequestMustNameAnExistingSession) {
  UploadOutcome outcome =
      UploadBatches(*stub_, calibd_->admin_token(), "robots/hand-1/sessions/nope", Batches(0, 1));
  EXPECT_EQ(outcome.status.error_code(), grpc::StatusCode::NOT_FOUND);
  outcome = UploadBatches(*stub_, calibd_->admin_token(), "", Batches(0, 1));
  EXPECT_EQ(outcome.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(outcome.status.error_message(), HasSubstr("session"));
}

}  // namespace
}  // namespace calib::testing
