// Sample upload, upload status and read-back of CalibServiceImpl.
#include <deque>
#include <future>
#include <thread>

#include "absl/strings/str_format.h"
#include "absl/synchronization/mutex.h"
#include "server/calib_service.h"
#include "server/resource_names.h"
#include "server/status_convert.h"

namespace calib::server {
namespace {

using UploadStream = grpc::ServerReaderWriter<v1::UploadSamplesResponse, v1::UploadSamplesRequest>;

// Sends each batch's ack as soon as storage has committed it, on its own
// thread, while the handler keeps reading (gRPC allows one reader and one
// writer on a stream at a time). Acks go out in batch order and stop at the
// first batch storage refuses. Push() blocks while `window` batches await
// their commit: backpressure on the client.
class AckWriter {
 public:
  AckWriter(UploadStream* stream, int window)
      : stream_(stream), window_(window), thread_([this] { Run(); }) {}
  ~AckWriter() { Finish(); }

  // False once a commit was refused (stop reading: nothing more is acked).
  bool Push(std::future<absl::StatusOr<storage::AppendResult>> result) {
    absl::MutexLock lock(&mu_);
    mu_.Await(absl::Condition(
        +[](AckWriter* w) {
          return static_cast<int>(w->pending_.size()) < w->window_ || !w->failure_.ok();
        },
        this));
    if (!failure_.ok()) return false;
    pending_.push_back(std::move(result));
    return true;
  }

  // Waits until every pushed batch is committed (or refused) and acked; then
  // returns the first refusal, if any.
  absl::Status Finish() {
    {
      absl::MutexLock lock(&mu_);
      closed_ = true;
    }
    if (thread_.joinable()) thread_.join();
    absl::MutexLock lock(&mu_);
    return failure_;
  }

 private:
  void Run() {
    while (true) {
      std::future<absl::StatusOr<storage::AppendResult>> next;
      {
        absl::MutexLock lock(&mu_);
        mu_.Await(absl::Condition(
            +[](AckWriter* w) { return !w->pending_.empty() || w->closed_; }, this));
        if (pending_.empty()) return;
        next = std::move(pending_.front());
      }
      // Wait for the commit without the lock, so Push() can queue more.
      absl::StatusOr<storage::AppendResult> result = next.get();
      absl::MutexLock lock(&mu_);
      pending_.pop_front();
      if (!failure_.ok()) continue;  // drain what was queued; ack nothing past a refusal
      if (!result.ok()) {
        failure_ = result.status();
        continue;
      }
      v1::UploadSamplesResponse ack;
      ack.set_seq(result->seq);
      ack.set_duplicate(result->duplicate);
      ack.set_mocap_frames(result->mocap_frames);
      ack.set_sensor_samples(result->sensor_samples);
      stream_->Write(ack);
    }
  }

  UploadStream* stream_;
  const int window_;
  absl::Mutex mu_;
  std::deque<std::future<absl::StatusOr<storage::AppendResult>>> pending_ ABSL_GUARDED_BY(mu_);
  absl::Status failure_ ABSL_GUARDED_BY(mu_);
  bool closed_ ABSL_GUARDED_BY(mu_) = false;
  std::thread thread_;
};

std::string FullName(const SessionName& name) {
  return SessionResourceName(name.robot_id, name.session_id);
}

storage::BatchRow ToBatchRow(const SessionName& name, const v1::SampleBatch& batch,
                             const BatchChecker& checker) {
  storage::BatchRow row;
  row.robot_id = name.robot_id;
  row.session_id = name.session_id;
  row.seq = batch.seq();
  row.payload = batch.SerializeAsString();
  row.content_hash = ContentHash(row.payload);
  row.summary = checker.Summarize(batch).SerializeAsString();
  row.mocap_frames = batch.mocap().timestamps_s_size();
  row.sensor_samples = batch.sensors().timestamps_s_size();
  if (row.mocap_frames > 0) {
    row.mocap_first_s = batch.mocap().timestamps_s(0);
    row.mocap_last_s = batch.mocap().timestamps_s(row.mocap_frames - 1);
  }
  if (row.sensor_samples > 0) {
    row.sensor_first_s = batch.sensors().timestamps_s(0);
    row.sensor_last_s = batch.sensors().timestamps_s(row.sensor_samples - 1);
  }
  return row;
}

}  // namespace

absl::Status CalibServiceImpl::DoUpload(const Principal& who, UploadStream* stream) {
  v1::UploadSamplesRequest request;
  if (!stream->Read(&request)) return absl::OkStatus();  // client sent nothing
  if (shutting_down_.load()) {
    return absl::UnavailableError("calibd is shutting down; retry against the restarted server");
  }

  // The first message names the session; everything about it is checked once.
  absl::StatusOr<SessionName> name = ParseSessionName(request.session(), "session");
  if (!name.ok()) return name.status();
  if (absl::Status s = Authorize(who, Action::kWriteSession, name->robot_id); !s.ok()) return s;
  absl::StatusOr<v1::Robot> robot = LoadRobot(name->robot_id);
  if (!robot.ok()) return robot.status();
  absl::StatusOr<storage::SessionRow> session = db_->GetSession(name->robot_id, name->session_id);
  if (!session.ok()) return session.status();
  if (session->state == storage::SessionState::kSealed) {
    return absl::FailedPreconditionError(
        absl::StrFormat("session \"%s\" is sealed; uploads are refused",
                        SessionResourceName(name->robot_id, name->session_id)));
  }
  const BatchChecker checker(robot->config(), options_.limits);

  AckWriter acks(stream, options_.upload_window);
  // A batch refused by the checks; reported unless an earlier batch's commit
  // was refused first (that error explains the session's state better).
  absl::Status rejected;
  do {
    if (!request.session().empty() && request.session() != FullName(*name)) {
      rejected = absl::InvalidArgumentError(
          absl::StrFormat("batch seq=%d: session \"%s\" differs from the stream's session \"%s\"",
                          request.batch().seq(), request.session(), FullName(*name)));
      break;
    }
    const v1::SampleBatch& batch = request.batch();
    if (absl::Status s = checker.Check(batch); !s.ok()) {
      rejected = s;
      break;
    }
    if (!acks.Push(db_->AppendBatch(ToBatchRow(*name, batch, checker)))) break;
    // On shutdown the current batch is finished, then the stream ends.
    if (shutting_down_.load()) {
      if (absl::Status s = acks.Finish(); !s.ok()) return s;
      absl::StatusOr<storage::UploadStatusRow> status =
          db_->GetUploadStatus(name->robot_id, name->session_id);
      return absl::UnavailableError(absl::StrFormat(
          "calibd is shutting down; batches up to seq %d are committed; resume at seq %d",
          status.ok() ? status->next_seq - 1 : -1, status.ok() ? status->next_seq : -1));
    }
  } while (stream->Read(&request));

  // Everything queued before a failure is still committed or refused by
  // storage; wait for it and ack what committed.
  absl::Status failure = acks.Finish();
  return failure.ok() ? rejected : failure;
}

grpc::Status CalibServiceImpl::UploadSamples(grpc::ServerContext* context, UploadStream* stream) {
  absl::StatusOr<Principal> who = Authenticate(context);
  if (!who.ok()) return ToGrpcStatus(who.status());
  return ToGrpcStatus(DoUpload(*who, stream));
}

grpc::Status CalibServiceImpl::GetUploadStatus(grpc::ServerContext* context,
                                               const v1::GetUploadStatusRequest* request,
                                               v1::UploadStatus* response) {
  absl::StatusOr<SessionName> name =
      AuthorizeSession(context, request->session(), "session", Action::kReadRobot);
  if (!name.ok()) return ToGrpcStatus(name.status());
  absl::StatusOr<storage::UploadStatusRow> status =
      db_->GetUploadStatus(name->robot_id, name->session_id);
  if (!status.ok()) return ToGrpcStatus(status.status());
  response->set_session(request->session());
  response->set_next_seq(status->next_seq);
  response->set_mocap_frames(status->mocap_frames);
  response->set_sensor_samples(status->sensor_samples);
  response->set_last_mocap_timestamp_s(status->last_mocap_s);
  response->set_last_sensor_timestamp_s(status->last_sensor_s);
  response->set_state(status->state == storage::SessionState::kSealed ? v1::Session::SEALED
                                                                      : v1::Session::OPEN);
  return grpc::Status::OK;
}

grpc::Status CalibServiceImpl::ReadSamples(grpc::ServerContext* context,
                                           const v1::ReadSamplesRequest* request,
                                           grpc::ServerWriter<v1::SampleBatch>* writer) {
  absl::StatusOr<SessionName> name =
      AuthorizeSession(context, request->session(), "session", Action::kReadRobot);
  if (!name.ok()) return ToGrpcStatus(name.status());
  if (request->start_seq() < 0) {
    return ToGrpcStatus(absl::InvalidArgumentError(
        absl::StrFormat("start_seq is %d; must be >= 0", request->start_seq())));
  }
  // Existence first, so an unknown session is NOT_FOUND rather than empty.
  absl::StatusOr<storage::SessionRow> session = db_->GetSession(name->robot_id, name->session_id);
  if (!session.ok()) return ToGrpcStatus(session.status());

  // Read a few batches at a time and write them with no storage connection
  // held, so slow clients cannot pin the reader pool or the WAL. Committed
  // batches never change, so chunked reads see the same data one read would.
  constexpr int kBatchesPerRead = 8;
  int64_t next_seq = request->start_seq();
  while (!context->IsCancelled()) {
    std::vector<v1::SampleBatch> chunk;
    absl::Status corrupt;
    absl::Status read =
        db_->ReadBatches(name->robot_id, name->session_id, next_seq, [&](storage::BatchRow& row) {
          if (!chunk.emplace_back().ParseFromString(row.payload)) {
            corrupt = absl::DataLossError(
                absl::StrFormat("batch seq=%d: stored payload is corrupt", row.seq));
            return false;
          }
          return static_cast<int>(chunk.size()) < kBatchesPerRead;
        });
    if (!read.ok()) return ToGrpcStatus(read);
    if (!corrupt.ok()) return ToGrpcStatus(corrupt);
    for (const v1::SampleBatch& batch : chunk) {
      if (!writer->Write(batch)) return grpc::Status(grpc::StatusCode::CANCELLED, "client gone");
    }
    if (static_cast<int>(chunk.size()) < kBatchesPerRead) break;
    next_seq = chunk.back().seq() + 1;
  }
  if (context->IsCancelled()) return grpc::Status(grpc::StatusCode::CANCELLED, "client cancelled");
  return grpc::Status::OK;
}

}  // namespace calib::server
