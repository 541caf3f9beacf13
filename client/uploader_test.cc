#include "client/uploader.h"

#include <gmock/gmock.h>
#include <grpcpp/security/server_credentials.h>
#include <grpcpp/server.h>
#include <grpcpp/server_builder.h>
#include <gtest/gtest.h>

#include <atomic>
#include <mutex>

#include "formats/batching.h"
#include "client/client.h"

namespace calib::client {
namespace {

using ::testing::HasSubstr;

constexpr char kSession[] = "robots/hand-1/sessions/s1";

// An in-memory UploadSamples/GetUploadStatus with the server's rules: token
// required, seq without gaps, identical re-sends acked as duplicates.
class FakeCalibService final : public calib::v1::CalibService::Service {
 public:
  grpc::Status GetUploadStatus(grpc::ServerContext* context,
                               const calib::v1::GetUploadStatusRequest* request,
                               calib::v1::UploadStatus* response) override {
    if (grpc::Status auth = CheckToken(context); !auth.ok()) return auth;
    std::lock_guard<std::mutex> lock(mu_);
    response->set_session(request->session());
    response->set_next_seq(static_cast<int64_t>(stored_.size()));
    response->set_mocap_frames(mocap_frames_);
    response->set_sensor_samples(sensor_samples_);
    response->set_state(calib::v1::Session::OPEN);
    return grpc::Status::OK;
  }

  grpc::Status UploadSamples(
      grpc::ServerContext* context,
      grpc::ServerReaderWriter<calib::v1::UploadSamplesResponse, calib::v1::UploadSamplesRequest>*
          stream) override {
    if (grpc::Status auth = CheckToken(context); !auth.ok()) return auth;
    calib::v1::UploadSamplesRequest request;
    if (stall()) {
      // Reads everything, acks nothing: ends when the client cancels.
      while (stream->Read(&request)) {
      }
      return grpc::Status::OK;
    }
    bool first = true;
    while (stream->Read(&request)) {
      std::unique_lock<std::mutex> lock(mu_);
      if (first && request.session() != kSession) {
        return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "session: must name the session");
      }
      first = false;
      const calib::v1::SampleBatch& batch = request.batch();
      max_received_seq_ = std::max<int64_t>(max_received_seq_, batch.seq());
      ++requests_;
      if (batch.mocap().timestamps_s_size() > 0 && batch.mocap().timestamps_s(0) < 0) {
        return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                            "batch " + std::to_string(batch.seq()) + ": mocap.timestamps_s[0]");
      }
      calib::v1::UploadSamplesResponse ack;
      ack.set_seq(batch.seq());
      if (batch.seq() < static_cast<int64_t>(stored_.size())) {
        if (stored_[batch.seq()] != batch.SerializeAsString()) {
          return grpc::Status(grpc::StatusCode::ALREADY_EXISTS,
                              "batch " + std::to_string(batch.seq()) + " differs");
        }
        ack.set_duplicate(true);
      } else if (batch.seq() == static_cast<int64_t>(stored_.size())) {
        stored_.push_back(batch.SerializeAsString());
        mocap_frames_ += batch.mocap().timestamps_s_size();
        sensor_samples_ += batch.sensors().timestamps_s_size();
        if (drop_after_ > 0 && static_cast<int64_t>(stored_.size()) == drop_after_) {
          drop_after_ = 0;
          return grpc::Status(grpc::StatusCode::UNAVAILABLE, "connection reset");
        }
      } else {
        return grpc::Status(grpc::StatusCode::FAILED_PRECONDITION, "seq gap");
      }
      ack.set_mocap_frames(mocap_frames_);
      ack.set_sensor_samples(sensor_samples_);
      lock.unlock();  // The client's progress callback reads the counters.
      stream->Write(ack);
    }
    return grpc::Status::OK;
  }

  // Fails the next stream with UNAVAILABLE once `batches` are stored.
  void DropAfter(int64_t batches) {
    std::lock_guard<std::mutex> lock(mu_);
    drop_after_ = batches;
  }
  // Makes every stream read batches without ever acking them.
  void Stall() {
    std::lock_guard<std::mutex> lock(mu_);
    stall_ = true;
  }
  bool stall() {
    std::lock_guard<std::mutex> lock(mu_);
    return stall_;
  }
  std::vector<std::string> stored() {
    std::lock_guard<std::mutex> lock(mu_);
    return stored_;
  }
  int64_t max_received_seq() {
    std::lock_guard<std::mutex> lock(mu_);
    return max_received_seq_;
  }
  int64_t requests() {
    std::lock_guard<std::mutex> lock(mu_);
    return requests_;
  }

 private:
  static grpc::Status CheckToken(grpc::ServerContext* context) {
    auto it = context->client_metadata().find("authorization");
    if (it == context->client_metadata().end() || it->second != "Bearer tok") {
      return grpc::Status(grpc::StatusCode::UNAUTHENTICATED, "authorization: missing token");
    }
    return grpc::Status::OK;
  }

  std::mutex mu_;
  std::vector<std::string> stored_;
  int64_t mocap_frames_ = 0;
  int64_t sensor_samples_ = 0;
  int64_t drop_after_ = 0;
  int64_t max_received_seq_ = -1;
  int64_t requests_ = 0;
  bool stall_ = false;
};

class UploaderTest : public ::testing::Test {
 protected:
  void SetUp() override {
    // A real loopback TCP server: the in-process transport does not buffer
    // messages, which a client that writes ahead of reading acks relies on
    // (HTTP/2 flow-control windows hold the small acks).
    grpc::ServerBuilder builder;
    builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port_);
    builder.RegisterService(&service_);
    server_ = builder.BuildAndStart();
    ASSERT_NE(port_, 0);
    connection_ = NewConnection("tok");
    for (int f = 0; f < 1000; ++f) {
      mocap_.timestamps_s.push_back(f * 0.01);
    }
    for (int s = 0; s < 1500; ++s) {
      sensors_.timestamps_s.push_back(s * 0.004);
      sensors_.raw.push_back(s);
    }
    mocap_.marker_ids = {};
    sensors_.joints = {"FFJ3"};
  }
  void TearDown() override { server_->Shutdown(); }

  std::unique_ptr<Connection> NewConnection(const std::string& token) {
    ConnectionOptions options;
    options.server = "127.0.0.1:" + std::to_string(port_);
    options.token = token;
    return std::make_unique<Connection>(CreateChannel(options));
  }

  absl::StatusOr<UploadResult> Upload(const formats::SampleBatcher& batcher, UploadOptions options,
                                      Connection* connection = nullptr) {
    options.retry_backoff = absl::ZeroDuration();
    Uploader uploader(&(connection ? connection : connection_.get())->calib(), std::move(options));
    return uploader.Upload(kSession, batcher.num_batches(),
                           [&](int64_t seq) { return batcher.Batch(seq); });
  }

  // An upload whose stream drops once `stored` batches are stored (the last
  // one's ack is lost), without a retry.
  absl::StatusOr<UploadResult> UploadInterruptedAfter(const formats::SampleBatcher& batcher,
                                                      int64_t stored) {
    service_.DropAfter(stored);
    UploadOptions no_retry;
    no_retry.max_attempts = 1;
    return Upload(batcher, no_retry);
  }
  static UploadOptions Resume() {
    UploadOptions options;
    options.resume = true;
    return options;
  }

  FakeCalibService service_;
  int port_ = 0;
  std::unique_ptr<grpc::Server> server_;
  std::unique_ptr<Connection> connection_;
  formats::MocapTable mocap_;
  formats::SensorTable sensors_;
};

TEST_F(UploaderTest, UploadsEveryBatchWithinTheWindow) {
  formats::SampleBatcher batcher(&mocap_, &sensors_, 100);
  ASSERT_EQ(batcher.num_batches(), 10);
  std::vector<int64_t> seen;
  UploadOptions options;
  options.window = 3;
  options.on_progress = [&](const UploadProgress& progress) {
    seen.push_back(progress.next_seq);
    EXPECT_EQ(progress.total_batches, 10);
    // Batches sent before this ack was read: at most `window` past the
    // previous ack.
    EXPECT_LE(service_.max_received_seq(), progress.next_seq - 1 + options.window - 1);
  };
  absl::StatusOr<UploadResult> result = Upload(batcher, options);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(seen, (std::vector<int64_t>{1, 2, 3, 4, 5, 6, 7, 8, 9, 10}));
  EXPECT_EQ(result->acked_batches, 10);
  EXPECT_EQ(result->duplicates, 0);
  EXPECT_EQ(result->committed_mocap_frames, 1000);
  EXPECT_EQ(result->committed_sensor_samples, 1500);
  EXPECT_EQ(result->session_mocap_frames, 1000);
  EXPECT_EQ(result->attempts, 1);
  std::vector<std::string> stored = service_.stored();
  ASSERT_EQ(stored.size(), 10u);
  for (int64_t seq = 0; seq < 10; ++seq)
    EXPECT_EQ(stored[seq], batcher.Batch(seq).SerializeAsString());
}

TEST_F(UploaderTest, UploadingAgainOnlyMakesDuplicates) {
  formats::SampleBatcher batcher(&mocap_, &sensors_, 100);
  ASSERT_TRUE(Upload(batcher, {}).ok());
  absl::StatusOr<UploadResult> again = Upload(batcher, {});
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_EQ(again->duplicates, 10);
  EXPECT_EQ(again->committed_mocap_frames, 0);
  EXPECT_EQ(again->session_mocap_frames, 1000);
  EXPECT_EQ(service_.stored().size(), 10u);
}

TEST_F(UploaderTest, ResumeStartsOneBatchBeforeNextSeq) {
  formats::SampleBatcher batcher(&mocap_, &sensors_, 100);
  absl::StatusOr<UploadResult> interrupted = UploadInterruptedAfter(batcher, 4);
  ASSERT_EQ(interrupted.status().code(), absl::StatusCode::kUnavailable);
  EXPECT_THAT(std::string(interrupted.status().message()),
              HasSubstr("(this upload committed 3 of its 10 batches)"));
  ASSERT_EQ(service_.stored().size(), 4u);

  absl::StatusOr<UploadResult> result = Upload(batcher, Resume());
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(result->first_seq, 3);
  EXPECT_EQ(result->acked_batches, 7);
  EXPECT_EQ(result->duplicates, 1);
  EXPECT_EQ(result->committed_mocap_frames, 600);
  EXPECT_EQ(service_.stored().size(), 10u);
}

TEST_F(UploaderTest, ResumeOfCompleteUploadSendsOnlyTheCheck) {
  formats::SampleBatcher batcher(&mocap_, &sensors_, 100);
  ASSERT_TRUE(Upload(batcher, {}).ok());
  const int64_t requests = service_.requests();
  absl::StatusOr<UploadResult> result = Upload(batcher, Resume());
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(result->acked_batches, 1);
  EXPECT_EQ(result->duplicates, 1);
  EXPECT_EQ(service_.requests(), requests + 1);
}

TEST_F(UploaderTest, ResumeWithDifferentBatchingFails) {
  formats::SampleBatcher batcher(&mocap_, &sensors_, 100);
  ASSERT_FALSE(UploadInterruptedAfter(batcher, 4).ok());

  // Other batch size: batch 3 differs, and the server says so.
  formats::SampleBatcher other(&mocap_, &sensors_, 50);
  absl::StatusOr<UploadResult> result = Upload(other, Resume());
  EXPECT_EQ(result.status().code(), absl::StatusCode::kAlreadyExists);
  EXPECT_THAT(std::string(result.status().message()), HasSubstr("batch 3 differs"));
  EXPECT_EQ(service_.stored().size(), 4u);
}

TEST_F(UploaderTest, ResumeWithFewerBatchesThanStoredFails) {
  formats::SampleBatcher batcher(&mocap_, &sensors_, 100);
  ASSERT_TRUE(Upload(batcher, {}).ok());
  formats::SampleBatcher bigger(&mocap_, &sensors_, 500);
  absl::StatusOr<UploadResult> result = Upload(bigger, Resume());
  EXPECT_EQ(result.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(std::string(result.status().message()), HasSubstr("already holds 10 batches"));
}

TEST_F(UploaderTest, RetriesWhenTheConnectionDrops) {
  formats::SampleBatcher batcher(&mocap_, &sensors_, 100);
  service_.DropAfter(6);
  absl::StatusOr<UploadResult> result = Upload(batcher, {});
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(result->attempts, 2);
  EXPECT_EQ(result->committed_mocap_frames, 1000);
  EXPECT_EQ(service_.stored().size(), 10u);
}

TEST_F(UploaderTest, ServerRejectionEndsTheUpload) {
  // The fake refuses a negative first timestamp: batch 5 starts at frame 500.
  for (int f = 500; f < 1000; ++f) mocap_.timestamps_s[f] = -1;
  formats::SampleBatcher batcher(&mocap_, &sensors_, 100);
  absl::StatusOr<UploadResult> result = Upload(batcher, {});
  EXPECT_EQ(result.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(result.status().message(),
            "batch 5: mocap.timestamps_s[0] (this upload committed 5 of its 10 batches)");
  EXPECT_EQ(service_.stored().size(), 5u);
}

// A refused upload counts only its own commits, not the batches the session
// held before it (which once read "1 of these 1 batches committed").
TEST_F(UploaderTest, RefusedUploadCountsOnlyItsOwnCommits) {
  formats::SampleBatcher batcher(&mocap_, &sensors_, 1000);
  ASSERT_EQ(batcher.num_batches(), 1);
  ASSERT_TRUE(Upload(batcher, {}).ok());
  // Other data under the same seq: refused, nothing stored.
  mocap_.timestamps_s[0] += 1e-3;
  formats::SampleBatcher other(&mocap_, &sensors_, 1000);
  absl::StatusOr<UploadResult> result = Upload(other, {});
  EXPECT_EQ(result.status().code(), absl::StatusCode::kAlreadyExists);
  EXPECT_EQ(result.status().message(),
            "batch 0 differs (this upload committed 0 of its 1 batches; the session held 1 "
            "before it)");
  EXPECT_EQ(service_.stored().size(), 1u);
}

TEST_F(UploaderTest, RefusedResumeCountsOnlyItsOwnCommits) {
  formats::SampleBatcher batcher(&mocap_, &sensors_, 100);
  ASSERT_FALSE(UploadInterruptedAfter(batcher, 4).ok());
  ASSERT_EQ(service_.stored().size(), 4u);
  // Resumed from batch 3 (the overlap check, a duplicate): 4 and 5 are
  // stored, 6 (from frame 600) is refused.
  for (int f = 600; f < 1000; ++f) mocap_.timestamps_s[f] = -1;
  absl::StatusOr<UploadResult> result = Upload(batcher, Resume());
  EXPECT_EQ(result.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(result.status().message(),
            "batch 6: mocap.timestamps_s[0] (this upload committed 2 of its 10 batches; the "
            "session held 4 before it)");
  EXPECT_EQ(service_.stored().size(), 6u);
}

TEST_F(UploaderTest, StalledServerTimesOut) {
  service_.Stall();
  formats::SampleBatcher batcher(&mocap_, &sensors_, 100);
  UploadOptions options;
  options.ack_timeout = absl::Milliseconds(200);
  absl::StatusOr<UploadResult> result = Upload(batcher, options);
  EXPECT_EQ(result.status().code(), absl::StatusCode::kDeadlineExceeded);
  EXPECT_THAT(std::string(result.status().message()),
              HasSubstr("no acknowledgement from the server for 200ms while waiting for batch 0"));
}

TEST_F(UploaderTest, NoTokenIsUnauthenticated) {
  std::unique_ptr<Connection> anonymous = NewConnection("");
  formats::SampleBatcher batcher(&mocap_, &sensors_, 100);
  absl::StatusOr<UploadResult> result = Upload(batcher, {}, anonymous.get());
  EXPECT_EQ(result.status().code(), absl::StatusCode::kUnauthenticated);
}

TEST_F(UploaderTest, NothingToUpload) {
  formats::SampleBatcher batcher(nullptr, nullptr);
  absl::StatusOr<UploadResult> result = Upload(batcher, {});
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(result->acked_batches, 0);
}

}  // namespace
}  // namespace calib::client
