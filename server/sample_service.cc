// Sample upload, upload status and read-back of CalibServiceImpl.
#include <deque>
#include <future>

#include "absl/strings/str_format.h"
#include "server/calib_service.h"
#include "server/resource_names.h"
#include "server/status_convert.h"

namespace calib::server {
namespace {

using UploadStream =
    grpc::ServerReaderWriter<v1::UploadSamplesResponse, v1::UploadSamplesRequest>;

// A batch handed to the storage writer whose commit has not been acked yet.
struct InFlight {
  int64_t seq;
  std::future<absl::StatusOr<storage::AppendResult>> result;
};

std::string FullName(const SessionName& name) {
  return SessionResourceName(name.robot_id, name.session_id);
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

  std::deque<InFlight> in_flight;
  // The first batch storage refused: none after it is acked.
  absl::Status failure;
  bool commit_refused = false;
  auto ack_oldest = [&]() {
    InFlight oldest = std::move(in_flight.front());
    in_flight.pop_front();
    absl::StatusOr<storage::AppendResult> result = oldest.result.get();
    if (!result.ok()) {
      commit_refused = true;
      if (failure.ok()) failure = result.status();
      return;
    }
    if (commit_refused) return;  // acks are in order: none past a refused batch
    v1::UploadSamplesResponse ack;
    ack.set_seq(result->seq);
    ack.set_duplicate(result->duplicate);
    ack.set_mocap_frames(result->mocap_frames);
    ack.set_sensor_samples(result->sensor_samples);
    stream->Write(ack);
  };
  auto drain = [&]() {
    while (!in_flight.empty()) ack_oldest();
  };

  // A batch refused by the checks; reported unless an earlier batch's commit
  // was refused first.
  absl::Status rejected;
  do {
    if (!request.session().empty() && request.session() != FullName(*name)) {
      rejected = absl::InvalidArgumentError(absl::StrFormat(
          "batch seq=%d: session \"%s\" differs from the stream's session \"%s\"",
          request.batch().seq(), request.session(), FullName(*name)));
      break;
    }
    const v1::SampleBatch& batch = request.batch();
    if (absl::Status s = checker.Check(batch); !s.ok()) {
      rejected = s;
      break;
    }
    storage::BatchRow row;
    row.robot_id = name->robot_id;
    row.session_id = name->session_id;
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
    in_flight.push_back({row.seq, db_->AppendBatch(std::move(row))});

    // Backpressure: keep at most upload_window batches waiting for commit, and
    // send acks for whatever has already committed.
    while (!in_flight.empty() &&
           (static_cast<int>(in_flight.size()) >= options_.upload_window ||
            in_flight.front().result.wait_for(std::chrono::seconds(0)) ==
                std::future_status::ready)) {
      ack_oldest();
    }
    if (!failure.ok()) break;
    // On shutdown the current batch is finished, then the stream ends.
    if (shutting_down_.load()) {
      drain();
      if (!failure.ok()) break;
      absl::StatusOr<storage::UploadStatusRow> status =
          db_->GetUploadStatus(name->robot_id, name->session_id);
      return absl::UnavailableError(absl::StrFormat(
          "calibd is shutting down; batches up to seq %d are committed; resume at seq %d",
          status.ok() ? status->next_seq - 1 : -1, status.ok() ? status->next_seq : -1));
    }
  } while (stream->Read(&request));

  // Everything queued before a failure is still committed or refused by
  // storage; wait for it and ack what committed.
  drain();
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
  absl::StatusOr<Principal> who = Authenticate(context);
  if (!who.ok()) return ToGrpcStatus(who.status());
  absl::StatusOr<SessionName> name = ParseSessionName(request->session(), "session");
  if (!name.ok()) return ToGrpcStatus(name.status());
  if (absl::Status s = Authorize(*who, Action::kReadRobot, name->robot_id); !s.ok()) {
    return ToGrpcStatus(s);
  }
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
  absl::StatusOr<Principal> who = Authenticate(context);
  if (!who.ok()) return ToGrpcStatus(who.status());
  absl::StatusOr<SessionName> name = ParseSessionName(request->session(), "session");
  if (!name.ok()) return ToGrpcStatus(name.status());
  if (absl::Status s = Authorize(*who, Action::kReadRobot, name->robot_id); !s.ok()) {
    return ToGrpcStatus(s);
  }
  if (request->start_seq() < 0) {
    return ToGrpcStatus(absl::InvalidArgumentError(
        absl::StrFormat("start_seq is %d; must be >= 0", request->start_seq())));
  }
  // Existence first, so an unknown session is NOT_FOUND rather than empty.
  absl::StatusOr<storage::SessionRow> session = db_->GetSession(name->robot_id, name->session_id);
  if (!session.ok()) return ToGrpcStatus(session.status());

  absl::Status corrupt;
  v1::SampleBatch batch;
  absl::Status read = db_->ReadBatches(
      name->robot_id, name->session_id, request->start_seq(), [&](storage::BatchRow& row) {
        if (context->IsCancelled()) return false;
        if (!batch.ParseFromString(row.payload)) {
          corrupt = absl::DataLossError(absl::StrFormat("batch seq=%d: stored payload is corrupt",
                                                        row.seq));
          return false;
        }
        return writer->Write(batch);
      });
  if (!read.ok()) return ToGrpcStatus(read);
  if (!corrupt.ok()) return ToGrpcStatus(corrupt);
  if (context->IsCancelled()) return grpc::Status(grpc::StatusCode::CANCELLED, "client cancelled");
  return grpc::Status::OK;
}

}  // namespace calib::server
