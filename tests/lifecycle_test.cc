// calibd's process lifecycle: health, crash (kill -9) and resume, SIGTERM.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <fstream>

#include "grpc_health/v1/health.grpc.pb.h"
#include "tests/calibd_process.h"
#include "tests/test_data.h"

namespace calib::testing {
namespace {

constexpr char kSession[] = "robots/hand-1/sessions/s1";

void CreateRobotAndSession(const CalibdProcess& calibd) {
  auto stub = calibd.Stub();
  grpc::ClientContext c1;
  calibd.Authorize(c1);
  v1::CreateRobotRequest robot;
  robot.set_robot_id("hand-1");
  robot.mutable_robot()->set_builtin_model("shadow_hand");
  v1::Robot created;
  ASSERT_TRUE(stub->CreateRobot(&c1, robot, &created).ok());
  grpc::ClientContext c2;
  calibd.Authorize(c2);
  v1::CreateSessionRequest session;
  session.set_parent("robots/hand-1");
  session.set_session_id("s1");
  session.mutable_session()->set_kind(v1::Session::TRACKING);
  v1::Session out;
  ASSERT_TRUE(stub->CreateSession(&c2, session, &out).ok());
}

std::vector<v1::SampleBatch> Batches(int count) {
  v1::RobotConfig config = BuiltinConfig();
  std::vector<v1::SampleBatch> batches;
  for (int i = 0; i < count; ++i) {
    batches.push_back(MakeBatch(config, {.seq = i, .mocap_frames = 200, .sensor_samples = 400}));
  }
  return batches;
}

std::vector<v1::SampleBatch> ReadBack(const CalibdProcess& calibd) {
  return ReadAllBatches(*calibd.Stub(), calibd.admin_token(), kSession);
}

int64_t NextSeq(const CalibdProcess& calibd) {
  return GetUploadStatus(*calibd.Stub(), calibd.admin_token(), kSession).next_seq();
}

using UploadStream = grpc::ClientReaderWriter<v1::UploadSamplesRequest, v1::UploadSamplesResponse>;

// Streams every batch to the session on a thread of its own, so the test can
// act on acks (kill or stop the server) while batches are still in flight.
std::thread WriteInBackground(UploadStream* stream, const std::vector<v1::SampleBatch>& batches) {
  return std::thread([stream, &batches] {
    for (size_t i = 0; i < batches.size(); ++i) {
      v1::UploadSamplesRequest request;
      if (i == 0) request.set_session(kSession);
      *request.mutable_batch() = batches[i];
      if (!stream->Write(request)) return;
    }
    stream->WritesDone();
  });
}

TEST(LifecycleTest, HealthServesWithoutAToken) {
  CalibdProcess calibd = CalibdProcess::StartOrDie(TempDir("life"));
  auto health = grpc::health::v1::Health::NewStub(calibd.Channel());
  grpc::ClientContext context;
  grpc::health::v1::HealthCheckRequest request;
  grpc::health::v1::HealthCheckResponse response;
  grpc::Status status = health->Check(&context, request, &response);
  ASSERT_TRUE(status.ok()) << status.error_message();
  EXPECT_EQ(response.status(), grpc::health::v1::HealthCheckResponse::SERVING);
}

TEST(LifecycleTest, KillDashNineMidUploadLosesNoAcknowledgedBatch) {
  const std::string dir = TempDir("life");
  std::vector<v1::SampleBatch> batches = Batches(40);
  int acked = 0;
  {
    CalibdProcess calibd = CalibdProcess::StartOrDie(dir);
    CreateRobotAndSession(calibd);
    auto stub = calibd.Stub();
    // Kill the server the moment the 15th ack arrives, with more in flight.
    grpc::ClientContext context;
    CalibdProcess::AuthorizeWith(context, calibd.admin_token());
    auto stream = stub->UploadSamples(&context);
    std::thread writer = WriteInBackground(stream.get(), batches);
    v1::UploadSamplesResponse ack;
    while (stream->Read(&ack)) {
      EXPECT_EQ(ack.seq(), acked);
      if (++acked == 15) calibd.Kill();
    }
    writer.join();
    EXPECT_FALSE(stream->Finish().ok());
  }
  ASSERT_GE(acked, 15);

  // Restart on the same file: every acknowledged batch is there exactly once.
  CalibdProcess calibd = CalibdProcess::StartOrDie(dir);
  const int64_t next = NextSeq(calibd);
  EXPECT_GE(next, acked);
  std::vector<v1::SampleBatch> stored = ReadBack(calibd);
  ASSERT_EQ(static_cast<int64_t>(stored.size()), next);
  for (size_t i = 0; i < stored.size(); ++i) {
    EXPECT_EQ(stored[i].SerializeAsString(), batches[i].SerializeAsString()) << i;
  }

  // Resume from next_seq; the rest goes in and nothing is doubled.
  std::vector<v1::SampleBatch> rest(batches.begin() + next, batches.end());
  auto stub = calibd.Stub();
  UploadOutcome resumed = UploadBatches(*stub, calibd.admin_token(), kSession, rest);
  ASSERT_TRUE(resumed.status.ok()) << resumed.status.error_message();
  EXPECT_EQ(NextSeq(calibd), 40);
  EXPECT_EQ(ReadBack(calibd).size(), 40u);
}

TEST(LifecycleTest, SigtermFinishesTheCurrentBatchAndExitsCleanly) {
  const std::string dir = TempDir("life");
  std::vector<v1::SampleBatch> batches = Batches(40);
  int acked = 0;
  grpc::Status final_status;
  {
    CalibdProcess calibd = CalibdProcess::StartOrDie(dir);
    CreateRobotAndSession(calibd);
    auto stub = calibd.Stub();
    grpc::ClientContext context;
    CalibdProcess::AuthorizeWith(context, calibd.admin_token());
    auto stream = stub->UploadSamples(&context);
    std::thread writer = WriteInBackground(stream.get(), batches);
    int exit_status = -1;
    std::thread terminator;
    v1::UploadSamplesResponse ack;
    while (stream->Read(&ack)) {
      if (++acked == 5) terminator = std::thread([&] { exit_status = calibd.Terminate(); });
    }
    writer.join();
    final_status = stream->Finish();
    if (terminator.joinable()) terminator.join();
    EXPECT_TRUE(WIFEXITED(exit_status)) << exit_status;
    EXPECT_EQ(WEXITSTATUS(exit_status), 0);
  }
  // Either the upload completed before the signal landed, or it was told to
  // resume; every acked batch is stored.
  if (!final_status.ok()) {
    EXPECT_EQ(final_status.error_code(), grpc::StatusCode::UNAVAILABLE)
        << final_status.error_message();
  }
  CalibdProcess calibd = CalibdProcess::StartOrDie(dir);
  EXPECT_GE(NextSeq(calibd), acked);
  EXPECT_EQ(static_cast<int64_t>(ReadBack(calibd).size()), NextSeq(calibd));
}

TEST(LifecycleTest, ServesTlsWithTheGivenCertificate) {
  // A self-signed certificate for localhost, made with the openssl CLI.
  const std::string dir = TempDir("life");
  const std::string cert = dir + "/cert.pem", key = dir + "/key.pem";
  ASSERT_EQ(RunCommand({"openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", key,
                        "-out", cert, "-days", "1", "-subj", "/CN=localhost", "-addext",
                        "subjectAltName=DNS:localhost,IP:127.0.0.1"}),
            0);
  CalibdProcess calibd = CalibdProcess::StartOrDie(dir, {"--tls-cert", cert, "--tls-key", key});
  std::ifstream in(cert);
  grpc::SslCredentialsOptions tls;
  tls.pem_root_certs.assign(std::istreambuf_iterator<char>(in), {});
  grpc::ChannelArguments args;
  args.SetSslTargetNameOverride("localhost");
  auto channel = grpc::CreateCustomChannel("127.0.0.1:" + std::to_string(calibd.port()),
                                           grpc::SslCredentials(tls), args);
  auto health = grpc::health::v1::Health::NewStub(channel);
  grpc::ClientContext context;
  grpc::health::v1::HealthCheckResponse response;
  grpc::Status status = health->Check(&context, {}, &response);
  ASSERT_TRUE(status.ok()) << status.error_message();
  EXPECT_EQ(response.status(), grpc::health::v1::HealthCheckResponse::SERVING);

  // Plaintext against the TLS port fails.
  auto plain = grpc::health::v1::Health::NewStub(calibd.Channel());
  grpc::ClientContext plain_context;
  plain_context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
  EXPECT_FALSE(plain->Check(&plain_context, {}, &response).ok());
}

TEST(LifecycleTest, RefusesPlaintextOnARemoteAddress) {
  std::string out;
  const char* calibd = std::getenv("CALIBD");
  ASSERT_NE(calibd, nullptr);
  int code = RunCommand({calibd, "--db", TempDir("life") + "/x.db", "--listen", "0.0.0.0:0"}, &out);
  EXPECT_NE(code, 0);
}

}  // namespace
}  // namespace calib::testing
