// UploadSamples on gRPC's callback API (the server-streaming calls are in
// stream_reactors.cc). The reactor's reactions run on gRPC's threads, its
// commit callbacks on the storage writer, its decoding on the upload
// workers, and the StreamSupervisor ticks it; no thread waits on a client.
// Its state is guarded by one mutex, never held while calling into the
// storage writer (whose callback may run inline), admitting to the
// supervisor (whose ticks lock the supervisor, then the reactor) or
// finishing the call (gRPC may delete the reactor at once).
#include <deque>
#include <optional>

#include <grpcpp/support/proto_buffer_reader.h>

#include "absl/strings/str_format.h"
#include "absl/synchronization/mutex.h"
#include "calib/check.h"
#include "server/calib_service.h"
#include "server/calibration_jobs.h"
#include "server/resource_names.h"
#include "server/status_convert.h"

namespace calib::server {
namespace {

std::string FullName(const SessionName& name) {
  return SessionResourceName(name.robot_id, name.session_id);
}

std::string IdleMessage(const StreamLimits& limits) {
  return absl::StrFormat("stream idle for %s, the limit (--stream-idle-timeout-s)",
                         absl::FormatDuration(limits.idle_timeout));
}

}  // namespace

// --- UploadSamples ----------------------------------------------------------

// Reads batches, has the upload workers decode, check and queue each to
// storage (at most `upload_window` awaiting their commit: past that it stops reading, which is
// backpressure on the client), and acks each in order as its commit completes.
// All of a stream's batches form one storage AppendChain, so once one is
// refused nothing after it is stored: every stored batch was acked, unless
// the client went away before reading its ack (then GetUploadStatus tells).
// gRPC's callback threads only move bytes: the CPU work on a batch runs on
// the upload workers, so other calls' reactions never wait behind it.
// The stream ends when the client half-closes, on the first refusal, on
// shutdown (after the batches in flight, with where to resume) or when idle.
class UploadReactor final
    : public grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer>,
      public SupervisedStream {
 public:
  UploadReactor(CalibServiceImpl* service, grpc::CallbackServerContext* context)
      : service_(service), context_(context), last_progress_(absl::Now()) {
    absl::StatusOr<Principal> who = service_->AdmitStream(context_, this);
    absl::Status admitted = who.status();
    if (admitted.ok()) who_ = *who;
    if (!admitted.ok()) {
      {
        absl::MutexLock lock(&mu_);
        finished_ = true;
      }
      Finish(ToGrpcStatus(admitted));
      return;
    }
    absl::MutexLock lock(&mu_);
    reading_ = true;
    StartRead(&received_);
  }

  void OnReadDone(bool ok) override {
    std::optional<grpc::Status> finish;
    {
      absl::MutexLock lock(&mu_);
      reading_ = false;
      last_progress_ = absl::Now();
      // A read still pending when the stream finished (a commit refused
      // after the next read had started) brings a batch past the refusal:
      // it is not stored, and no task may be queued, since gRPC deletes the
      // reactor once this reaction returns.
      if (finished_) return;
      if (ok) {
        // No next read (and no finish) until this batch is queued to
        // storage, so batches reach storage in stream order.
        queuing_ = true;
      } else {
        client_done_ = true;  // half-close, or the call was cancelled
        finish = FinishNowLocked();
      }
    }
    if (!ok) {
      FinishIf(finish);
      return;
    }
    service_->upload_workers_.Run([this] { Ingest(); });
  }

  void OnWriteDone(bool ok) override {
    std::optional<grpc::Status> finish;
    {
      absl::MutexLock lock(&mu_);
      writing_ = false;
      last_progress_ = absl::Now();
      if (!ok) {
        client_gone_ = true;  // nothing more can be acked; the commits still finish
        acks_.clear();
      }
      MaybeWriteLocked();
      finish = FinishNowLocked();
    }
    FinishIf(finish);
  }

  void OnTick(absl::Time now) override {
    std::optional<grpc::Status> finish;
    {
      absl::MutexLock lock(&mu_);
      if (finished_) return;
      if (service_->shutting_down_.load()) stopping_ = true;
      if (pending_ == 0 && now - last_progress_ > service_->streams_.limits().idle_timeout) {
        idle_ = true;
        // A write stuck on a client that does not read cannot be finished
        // cleanly; cancelling fails it, and OnWriteDone then finishes.
        if (writing_) context_->TryCancel();
      }
      finish = FinishNowLocked();
    }
    FinishIf(finish);
  }

  void OnDone() override {
    service_->streams_.Release(this);
    delete this;
  }

 private:
  // On an upload worker: decodes, checks and queues the batch just read.
  void Ingest() {
    absl::StatusOr<storage::BatchRow> row = Decode();
    if (!row.ok()) {
      std::optional<grpc::Status> finish;
      {
        absl::MutexLock lock(&mu_);
        queuing_ = false;
        if (rejected_.ok()) rejected_ = row.status();
        finish = FinishNowLocked();
      }
      FinishIf(finish);
      return;
    }
    {
      absl::MutexLock lock(&mu_);
      ++pending_;
      pending_bytes_.push_back(static_cast<int64_t>(row->payload.size()));
      service_->inflight_bytes_.fetch_add(pending_bytes_.back());
    }
    // Outside the lock: a malformed row calls back at once, on this thread.
    service_->db_->AppendBatch(
        std::move(*row), chain_,
        [this](absl::StatusOr<storage::AppendResult> result) { OnCommitted(std::move(result)); });
    std::optional<grpc::Status> finish;
    {
      absl::MutexLock lock(&mu_);
      queuing_ = false;
      // On shutdown the batch in flight is finished, then the stream ends.
      if (service_->shutting_down_.load()) stopping_ = true;
      MaybeReadLocked();
      finish = FinishNowLocked();
    }
    FinishIf(finish);
  }

  // The stored row of the message just read, once it is checked. Runs while
  // queuing_, which makes it the only user of the decode state.
  absl::StatusOr<storage::BatchRow> Decode() {
    std::string payload;
    absl::Status decoded;
    {
      grpc::ProtoBufferReader wire(&received_);
      decoded = DecodeUploadRequest(wire, received_.Length(), request_, payload);
    }
    received_.Clear();
    if (!decoded.ok()) return decoded;
    if (absl::Status s = Accept(); !s.ok()) return s;
    return ToBatchRow(name_->robot_id, name_->session_id, request_.batch(), std::move(payload),
                      *checker_);
  }

  // Checks the message just decoded; on the first one, sets up the stream.
  absl::Status Accept() {
    if (!name_.has_value()) {
      // The first message names the session; everything about it is checked once.
      absl::StatusOr<SessionName> name = ParseSessionName(request_.session(), "session");
      if (!name.ok()) return name.status();
      if (absl::Status s = Authorize(who_, Action::kWriteSession, name->robot_id); !s.ok()) {
        return s;
      }
      absl::StatusOr<v1::Robot> robot = service_->LoadRobot(name->robot_id);
      if (!robot.ok()) return robot.status();
      absl::StatusOr<storage::SessionRow> session =
          service_->db_->GetSession(name->robot_id, name->session_id);
      if (!session.ok()) return session.status();
      if (session->state == storage::SessionState::kSealed) {
        return absl::FailedPreconditionError(absl::StrFormat(
            "session \"%s\" is sealed; uploads are refused", FullName(*name)));
      }
      name_ = *name;
      checker_.emplace(robot->config(), service_->options_.limits);
    }
    if (!request_.session().empty() && request_.session() != FullName(*name_)) {
      return absl::InvalidArgumentError(
          absl::StrFormat("batch seq=%d: session %s differs from the stream's session \"%s\"",
                          request_.batch().seq(), QuoteForError(request_.session()),
                          FullName(*name_)));
    }
    return checker_->Check(request_.batch());
  }

  // Runs on the storage writer thread (or inline for a malformed row).
  void OnCommitted(absl::StatusOr<storage::AppendResult> result) {
    std::optional<grpc::Status> finish;
    {
      absl::MutexLock lock(&mu_);
      Committed(std::move(result));
      finish = FinishNowLocked();
    }
    FinishIf(finish);
  }

  void Committed(absl::StatusOr<storage::AppendResult> result)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    --pending_;
    // Commits complete in queue order, so this is the oldest pending batch.
    service_->inflight_bytes_.fetch_sub(pending_bytes_.front());
    pending_bytes_.pop_front();
    last_progress_ = absl::Now();
    if (!failure_.ok()) {
      // Past a refusal nothing is acked (and the chain stored nothing).
    } else if (!result.ok()) {
      failure_ = result.status();
    } else if (!client_gone_) {
      v1::UploadSamplesResponse ack;
      ack.set_seq(result->seq);
      ack.set_duplicate(result->duplicate);
      ack.set_mocap_frames(result->mocap_frames);
      ack.set_sensor_samples(result->sensor_samples);
      bool own_buffer;
      // Serializing a message of four scalars into a fresh buffer cannot fail.
      CALIB_CHECK(grpc::SerializationTraits<v1::UploadSamplesResponse>::Serialize(
                      ack, &acks_.emplace_back(), &own_buffer)
                      .ok());
    }
    MaybeWriteLocked();
    MaybeReadLocked();
  }

  bool StoppingLocked() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    return client_done_ || client_gone_ || stopping_ || idle_ || !rejected_.ok() ||
           !failure_.ok();
  }

  void MaybeReadLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    if (reading_ || queuing_ || finished_ || StoppingLocked()) return;
    if (pending_ >= service_->options_.upload_window) return;  // resumed by OnCommitted
    // Past the server's in-flight budget a stream waits for its own commits
    // (so every stream keeps at least one batch in flight and never stalls).
    if (pending_ > 0 &&
        service_->inflight_bytes_.load() > service_->options_.max_inflight_bytes) {
      return;  // resumed by OnCommitted
    }
    reading_ = true;
    StartRead(&received_);
  }

  void MaybeWriteLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    if (writing_ || acks_.empty() || finished_) return;
    writing_ = true;
    current_ack_ = std::move(acks_.front());
    acks_.pop_front();
    StartWrite(&current_ack_);
  }

  // The status to finish with, once the stream is stopping and nothing is in
  // flight: no batch being decoded or committed (their tasks and callbacks
  // need this object), no ack left to write. Marks the stream finished; the
  // caller passes the status to FinishIf after releasing mu_.
  std::optional<grpc::Status> FinishNowLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    if (finished_ || !StoppingLocked()) return std::nullopt;
    if (queuing_ || pending_ > 0 || writing_ || !acks_.empty()) return std::nullopt;
    finished_ = true;
    return ToGrpcStatus(FinalStatusLocked());
  }

  // Calls Finish outside mu_, as the caller's last use of this object: on an
  // upload worker or the storage writer (not a gRPC reaction), gRPC may run
  // OnDone, which deletes the reactor, as soon as Finish is called.
  void FinishIf(const std::optional<grpc::Status>& status) ABSL_LOCKS_EXCLUDED(mu_) {
    if (status.has_value()) Finish(*status);
  }

  absl::Status FinalStatusLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    // A refused commit explains the session's state better than a later
    // batch's own refusal.
    if (!failure_.ok()) return failure_;
    if (!rejected_.ok()) return rejected_;
    if (client_done_ || client_gone_) return absl::OkStatus();
    std::string resume;
    if (name_.has_value()) {
      absl::StatusOr<storage::UploadStatusRow> status =
          service_->db_->GetUploadStatus(name_->robot_id, name_->session_id);
      if (status.ok()) {
        resume = absl::StrFormat("; batches up to seq %d are committed; resume at seq %d",
                                 status->next_seq - 1, status->next_seq);
      }
    }
    if (stopping_) return absl::UnavailableError("calibd is shutting down" + resume);
    return absl::UnavailableError(IdleMessage(service_->streams_.limits()) + resume);
  }

  CalibServiceImpl* const service_;
  grpc::CallbackServerContext* const context_;
  Principal who_;
  const std::shared_ptr<storage::AppendChain> chain_ = std::make_shared<storage::AppendChain>();

  // The decode state: filled by gRPC while reading_, then used by Decode()
  // while queuing_; the two never overlap, and the stream finishes (reading
  // name_) only when neither is in flight. Kept across batches, so the
  // message's arrays are reused rather than allocated per batch.
  grpc::ByteBuffer received_;
  v1::UploadSamplesRequest request_;
  std::optional<SessionName> name_;
  std::optional<BatchChecker> checker_;

  absl::Mutex mu_;
  std::deque<grpc::ByteBuffer> acks_ ABSL_GUARDED_BY(mu_);  // serialized acks, in order
  grpc::ByteBuffer current_ack_ ABSL_GUARDED_BY(mu_);
  int pending_ ABSL_GUARDED_BY(mu_) = 0;  // queued to storage, not yet committed
  std::deque<int64_t> pending_bytes_ ABSL_GUARDED_BY(mu_);  // their payload sizes, in order
  bool reading_ ABSL_GUARDED_BY(mu_) = false;
  bool queuing_ ABSL_GUARDED_BY(mu_) = false;  // a read batch not yet handed to storage
  bool writing_ ABSL_GUARDED_BY(mu_) = false;
  bool finished_ ABSL_GUARDED_BY(mu_) = false;
  bool client_done_ ABSL_GUARDED_BY(mu_) = false;  // no more messages will come
  bool client_gone_ ABSL_GUARDED_BY(mu_) = false;  // acks can no longer be sent
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;     // server shutdown
  bool idle_ ABSL_GUARDED_BY(mu_) = false;
  absl::Status rejected_ ABSL_GUARDED_BY(mu_);  // a batch refused by the checks
  absl::Status failure_ ABSL_GUARDED_BY(mu_);   // a batch refused by storage
  absl::Time last_progress_ ABSL_GUARDED_BY(mu_);
};

grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer>* CalibServiceImpl::UploadSamples(grpc::CallbackServerContext* context) {
  return new UploadReactor(this, context);
}

}  // namespace calib::server
