// Streams cannot starve the server: idle streams hold no thread, one token
// cannot hold more than its share, idle streams end with where to resume,
// and health says NOT_SERVING while every stream slot is taken. Through the
// real calibd and the generated stubs.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <thread>

#include "absl/strings/str_cat.h"
#include "grpc_health/v1/health.grpc.pb.h"
#include "tests/calibd_process.h"
#include "tests/test_data.h"

namespace calib::testing {
namespace {

using ::testing::HasSubstr;
using UploadStream =
    grpc::ClientReaderWriter<v1::UploadSamplesRequest, v1::UploadSamplesResponse>;

// One upload stream the test holds open.
struct OpenUpload {
  std::unique_ptr<grpc::ClientContext> context = std::make_unique<grpc::ClientContext>();
  std::unique_ptr<UploadStream> stream;
};

class StreamLimitsTest : public ::testing::Test {
 protected:
  void Start(const std::vector<std::string>& flags) {
    calibd_ = std::make_unique<CalibdProcess>(CalibdProcess::StartOrDie(TempDir("streams"), flags));
    stub_ = calibd_->Stub();
    grpc::ClientContext context;
    calibd_->Authorize(context);
    v1::CreateRobotRequest robot;
    robot.set_robot_id("hand-1");
    robot.mutable_robot()->set_builtin_model("shadow_hand");
    v1::Robot created;
    ASSERT_TRUE(stub_->CreateRobot(&context, robot, &created).ok());
    robot_token_ = calibd_->CreateToken("robot", "hand-1");
  }

  std::string CreateSession(int i) {
    grpc::ClientContext context;
    calibd_->Authorize(context);
    v1::CreateSessionRequest request;
    request.set_parent("robots/hand-1");
    request.set_session_id(absl::StrCat("s", i));
    request.mutable_session()->set_kind(v1::Session::TRACKING);
    v1::Session out;
    grpc::Status status = stub_->CreateSession(&context, request, &out);
    EXPECT_TRUE(status.ok()) << status.error_message();
    return out.name();
  }

  // Opens an upload to `session` with the robot token and sends batch 0;
  // returns the ack if the stream was admitted (nullopt: it was ended).
  std::optional<v1::UploadSamplesResponse> OpenAndSendOne(const std::string& session,
                                                          OpenUpload& upload) {
    CalibdProcess::AuthorizeWith(*upload.context, robot_token_);
    upload.stream = stub_->UploadSamples(upload.context.get());
    v1::UploadSamplesRequest request;
    request.set_session(session);
    *request.mutable_batch() =
        MakeBatch(BuiltinConfig(), {.seq = 0, .mocap_frames = 20, .sensor_samples = 40});
    upload.stream->Write(request);
    v1::UploadSamplesResponse ack;
    if (!upload.stream->Read(&ack)) return std::nullopt;
    return ack;
  }

  // Latencies of `n` unary calls from another client (the admin), in ms;
  // every call must succeed.
  std::vector<double> UnaryLatenciesMs(int n) {
    std::vector<double> ms;
    for (int i = 0; i < n; ++i) {
      grpc::ClientContext context;
      calibd_->Authorize(context);
      context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
      v1::GetRobotRequest request;
      request.set_name("robots/hand-1");
      v1::Robot robot;
      const auto start = std::chrono::steady_clock::now();
      grpc::Status status = stub_->GetRobot(&context, request, &robot);
      ms.push_back(
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
              .count());
      EXPECT_TRUE(status.ok()) << "unary call " << i << ": " << status.error_message();
    }
    std::sort(ms.begin(), ms.end());
    return ms;
  }

  // ReadSamples of `session` from `start_seq` with `token`, given 30 s: the
  // batches received (when `batches` is given) and the final status.
  grpc::Status ReadSession(const std::string& token, const std::string& session,
                           int64_t start_seq, std::vector<v1::SampleBatch>* batches = nullptr) {
    grpc::ClientContext context;
    CalibdProcess::AuthorizeWith(context, token);
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    v1::ReadSamplesRequest request;
    request.set_session(session);
    request.set_start_seq(start_seq);
    auto reader = stub_->ReadSamples(&context, request);
    v1::SampleBatch batch;
    while (reader->Read(&batch)) {
      if (batches != nullptr) batches->push_back(batch);
    }
    return reader->Finish();
  }

  grpc::health::v1::HealthCheckResponse::ServingStatus Health() {
    auto health = grpc::health::v1::Health::NewStub(calibd_->Channel());
    grpc::ClientContext context;
    grpc::health::v1::HealthCheckRequest request;
    grpc::health::v1::HealthCheckResponse response;
    EXPECT_TRUE(health->Check(&context, request, &response).ok());
    return response.status();
  }

  std::unique_ptr<CalibdProcess> calibd_;
  std::unique_ptr<v1::CalibService::Stub> stub_;
  std::string robot_token_;
};

void PrintLatencies(const char* label, const std::vector<double>& ms) {
  std::printf("%s: %zu GetRobot calls, p50 %.2f ms, p99 %.2f ms, max %.2f ms\n", label, ms.size(),
              ms[ms.size() / 2], ms[ms.size() * 99 / 100], ms.back());
}

// The sync server ran out of its 32 threads at about 30 idle uploads; on the
// callback API 200 idle uploads from one token hold none.
TEST_F(StreamLimitsTest, TwoHundredIdleUploadsDoNotStarveOtherClients) {
  constexpr int kStreams = 200;
  Start({"--max-streams-per-token", "250"});
  std::vector<std::string> sessions;
  for (int i = 0; i < kStreams; ++i) sessions.push_back(CreateSession(i));
  const std::vector<double> before = UnaryLatenciesMs(100);

  std::vector<OpenUpload> uploads(kStreams);
  for (int i = 0; i < kStreams; ++i) {
    std::optional<v1::UploadSamplesResponse> ack = OpenAndSendOne(sessions[i], uploads[i]);
    ASSERT_TRUE(ack.has_value()) << "stream " << i << " was not admitted";
    EXPECT_EQ(ack->seq(), 0);
  }
  // All 200 are open and idle now.
  const std::vector<double> during = UnaryLatenciesMs(100);
  EXPECT_EQ(Health(), grpc::health::v1::HealthCheckResponse::SERVING);
  PrintLatencies("before the idle streams", before);
  PrintLatencies("with 200 idle uploads open", during);

  for (OpenUpload& upload : uploads) {
    upload.stream->WritesDone();
    grpc::Status status = upload.stream->Finish();
    EXPECT_TRUE(status.ok()) << status.error_message();
  }
}

TEST_F(StreamLimitsTest, OneTokenCannotHoldMoreThanItsShare) {
  constexpr int kLimit = 8;
  Start({"--max-streams-per-token", std::to_string(kLimit)});
  std::vector<OpenUpload> uploads(kLimit + 3);
  int admitted = 0;
  for (size_t i = 0; i < uploads.size(); ++i) {
    std::optional<v1::UploadSamplesResponse> ack = OpenAndSendOne(CreateSession(i), uploads[i]);
    if (ack.has_value()) {
      ++admitted;
      continue;
    }
    grpc::Status status = uploads[i].stream->Finish();
    EXPECT_EQ(status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
    EXPECT_THAT(status.error_message(), HasSubstr("--max-streams-per-token"));
    uploads[i].stream.reset();
  }
  EXPECT_EQ(admitted, kLimit);
  // Another token is unaffected: the admin still gets its upload through.
  UploadOutcome other = UploadBatches(
      *stub_, calibd_->admin_token(), CreateSession(99),
      {MakeBatch(BuiltinConfig(), {.seq = 0, .mocap_frames = 20, .sensor_samples = 40})});
  EXPECT_TRUE(other.status.ok()) << other.status.error_message();
  EXPECT_EQ(other.acks.size(), 1u);
  for (OpenUpload& upload : uploads) {
    if (upload.stream == nullptr) continue;
    upload.stream->WritesDone();
    EXPECT_TRUE(upload.stream->Finish().ok());
  }
}

TEST_F(StreamLimitsTest, AnIdleUploadEndsSayingWhereToResume) {
  Start({"--stream-idle-timeout-s", "1"});
  OpenUpload upload;
  ASSERT_TRUE(OpenAndSendOne(CreateSession(0), upload).has_value());
  // Send nothing more: the server ends the stream.
  const auto start = std::chrono::steady_clock::now();
  v1::UploadSamplesResponse ack;
  EXPECT_FALSE(upload.stream->Read(&ack));
  grpc::Status status = upload.stream->Finish();
  std::printf("idle upload ended after %.2f s\n",
              std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
  EXPECT_EQ(status.error_code(), grpc::StatusCode::UNAVAILABLE);
  EXPECT_THAT(status.error_message(), HasSubstr("--stream-idle-timeout-s"));
  EXPECT_THAT(status.error_message(), HasSubstr("resume at seq 1"));
}

// With an in-flight budget far below what the uploads queue, they wait for
// their commits instead of queuing more: slower, but every batch is stored,
// in order, with nothing stalled.
TEST_F(StreamLimitsTest, UploadsPastTheInflightBudgetWaitAndLoseNothing) {
  Start({"--max-batch-bytes", std::to_string(1 << 20), "--max-inflight-mb", "1"});
  std::vector<v1::SampleBatch> batches;
  for (int i = 0; i < 12; ++i) {
    batches.push_back(MakeBatch(BuiltinConfig(), {.seq = i}));  // ~0.3 MB each
  }
  const std::string first = CreateSession(0), second = CreateSession(1);
  UploadOutcome a, b;
  std::thread other([&] { b = UploadBatches(*stub_, robot_token_, second, batches); });
  a = UploadBatches(*stub_, robot_token_, first, batches);
  other.join();
  for (const UploadOutcome* outcome : {&a, &b}) {
    EXPECT_TRUE(outcome->status.ok()) << outcome->status.error_message();
    ASSERT_EQ(outcome->acks.size(), batches.size());
    for (size_t i = 0; i < batches.size(); ++i) EXPECT_EQ(outcome->acks[i].seq(), i);
  }
}

// Health checks from another client, in ms; every one must say SERVING.
std::vector<double> HealthLatenciesMs(const std::shared_ptr<grpc::Channel>& channel, int n) {
  auto health = grpc::health::v1::Health::NewStub(channel);
  std::vector<double> ms;
  for (int i = 0; i < n; ++i) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
    grpc::health::v1::HealthCheckResponse response;
    const auto start = std::chrono::steady_clock::now();
    grpc::Status status = health->Check(&context, grpc::health::v1::HealthCheckRequest(), &response);
    ms.push_back(
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count());
    EXPECT_TRUE(status.ok()) << "health check " << i << ": " << status.error_message();
    EXPECT_EQ(response.status(), grpc::health::v1::HealthCheckResponse::SERVING);
  }
  std::sort(ms.begin(), ms.end());
  return ms;
}

// Downloads of a large session whose clients stop reading after the first
// batch hold neither a gRPC thread nor a read worker: with more of them
// open than calibd has threads of any kind, health and unary calls from
// another client succeed, another download of the whole session completes
// byte for byte, and each stalled stream, read again, delivers every batch.
TEST_F(StreamLimitsTest, StalledLargeDownloadsDoNotStarveOtherCalls) {
  constexpr int kStalled = 40;  // above the sync server's 32 threads of the past
  constexpr int kBatches = 24;  // ~0.5 MB each: three read chunks per stream
  Start({"--max-streams-per-token", "64"});
  const std::string session = CreateSession(0);
  std::vector<v1::SampleBatch> batches;
  for (int i = 0; i < kBatches; ++i) batches.push_back(MakeBatch(BuiltinConfig(), {.seq = i}));
  UploadOutcome uploaded = UploadBatches(*stub_, robot_token_, session, batches);
  ASSERT_TRUE(uploaded.status.ok()) << uploaded.status.error_message();

  // The stalled clients on a connection of their own, so that their full
  // flow-control windows cannot block the other calls' connection.
  grpc::ChannelArguments args;
  args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
  auto stalled_stub = v1::CalibService::NewStub(grpc::CreateCustomChannel(
      absl::StrCat("127.0.0.1:", calibd_->port()), grpc::InsecureChannelCredentials(), args));
  struct Download {
    grpc::ClientContext context;
    std::unique_ptr<grpc::ClientReader<v1::SampleBatch>> reader;
  };
  std::vector<Download> stalled(kStalled);
  v1::ReadSamplesRequest request;
  request.set_session(session);
  for (Download& d : stalled) {
    calibd_->Authorize(d.context);
    // A server that held a thread per stalled stream would hang here, not fail.
    d.context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    d.reader = stalled_stub->ReadSamples(&d.context, request);
    v1::SampleBatch first;
    ASSERT_TRUE(d.reader->Read(&first));
    EXPECT_EQ(first.SerializeAsString(), batches[0].SerializeAsString());
  }

  // All stalled now: the server has a batch written to each that no one takes.
  const std::vector<double> health = HealthLatenciesMs(calibd_->Channel(), 100);
  const std::vector<double> unary = UnaryLatenciesMs(100);
  PrintLatencies("with 40 stalled downloads open", unary);
  std::printf("health checks: p50 %.2f ms, p99 %.2f ms, max %.2f ms\n", health[50], health[99],
              health.back());
  std::vector<v1::SampleBatch> whole;
  grpc::Status status = ReadSession(calibd_->admin_token(), session, 0, &whole);
  EXPECT_TRUE(status.ok()) << status.error_message();
  ASSERT_EQ(whole.size(), batches.size());
  for (int i = 0; i < kBatches; ++i) {
    EXPECT_EQ(whole[i].SerializeAsString(), batches[i].SerializeAsString()) << "batch " << i;
  }

  for (Download& d : stalled) {
    int read = 1;
    v1::SampleBatch batch;
    while (d.reader->Read(&batch)) {
      EXPECT_EQ(batch.seq(), read);
      ++read;
    }
    EXPECT_EQ(read, kBatches);
    EXPECT_TRUE(d.reader->Finish().ok());
  }
}

// What ReadSamples checks, now made on a read worker, still ends the call
// with the right code; start_seq starts mid-session.
TEST_F(StreamLimitsTest, ReadSamplesChecksTheRequestBeforeStreaming) {
  Start({});
  const std::string session = CreateSession(0);
  std::vector<v1::SampleBatch> batches;
  for (int i = 0; i < 10; ++i) {
    batches.push_back(MakeBatch(BuiltinConfig(), {.seq = i, .mocap_frames = 20, .sensor_samples = 40}));
  }
  ASSERT_TRUE(UploadBatches(*stub_, robot_token_, session, batches).status.ok());
  auto read = [&](const std::string& token, const std::string& name, int64_t start_seq) {
    return ReadSession(token, name, start_seq).error_code();
  };
  std::vector<v1::SampleBatch> tail;
  ASSERT_TRUE(ReadSession(robot_token_, session, 7, &tail).ok());
  ASSERT_EQ(tail.size(), 3u);
  for (int i = 0; i < 3; ++i) EXPECT_EQ(tail[i].SerializeAsString(), batches[7 + i].SerializeAsString());
  EXPECT_EQ(read(robot_token_, session, -1), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(read(robot_token_, "robots/hand-1/sessions/nope", 0), grpc::StatusCode::NOT_FOUND);
  EXPECT_EQ(read(robot_token_, "not a name", 0), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(read("calib_bogus", session, 0), grpc::StatusCode::UNAUTHENTICATED);
  grpc::ClientContext create;
  calibd_->Authorize(create);
  v1::CreateRobotRequest robot;
  robot.set_robot_id("hand-2");
  robot.mutable_robot()->set_builtin_model("shadow_hand");
  v1::Robot created;
  ASSERT_TRUE(stub_->CreateRobot(&create, robot, &created).ok());
  const std::string other = calibd_->CreateToken("robot", "hand-2");
  EXPECT_EQ(read(other, session, 0), grpc::StatusCode::PERMISSION_DENIED);
}

TEST_F(StreamLimitsTest, HealthIsNotServingWhileEveryStreamSlotIsTaken) {
  Start({"--max-streams", "3", "--max-streams-per-token", "3"});
  std::vector<OpenUpload> uploads(3);
  for (int i = 0; i < 3; ++i) ASSERT_TRUE(OpenAndSendOne(CreateSession(i), uploads[i]));
  EXPECT_EQ(Health(), grpc::health::v1::HealthCheckResponse::NOT_SERVING);

  // Watch health while one stream closes: it must come back to SERVING.
  auto health = grpc::health::v1::Health::NewStub(calibd_->Channel());
  grpc::ClientContext watch_context;
  watch_context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
  auto watch = health->Watch(&watch_context, grpc::health::v1::HealthCheckRequest());
  grpc::health::v1::HealthCheckResponse update;
  ASSERT_TRUE(watch->Read(&update));
  EXPECT_EQ(update.status(), grpc::health::v1::HealthCheckResponse::NOT_SERVING);
  uploads[0].stream->WritesDone();
  ASSERT_TRUE(uploads[0].stream->Finish().ok());
  ASSERT_TRUE(watch->Read(&update));
  EXPECT_EQ(update.status(), grpc::health::v1::HealthCheckResponse::SERVING);
  watch_context.TryCancel();
  for (int i = 1; i < 3; ++i) {
    uploads[i].stream->WritesDone();
    EXPECT_TRUE(uploads[i].stream->Finish().ok());
  }
}

}  // namespace
}  // namespace calib::testing
