// The server-streaming calls of CalibServiceImpl on gRPC's callback API:
// ReadSamples and WatchCalibration (UploadSamples is in upload_reactor.cc).
//
// Each call is a reactor object: gRPC invokes its reactions (OnWriteDone,
// OnDone) on its own threads, the read workers fill ReadSamples' chunks and
// the StreamSupervisor ticks it; no thread waits on a client. Each reactor
// guards its state with one mutex, never held while admitting to the
// supervisor (whose ticks lock the supervisor, then the reactor).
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

bool Terminal(storage::CalibrationState s) {
  return s == storage::CalibrationState::kSucceeded || s == storage::CalibrationState::kFailed ||
         s == storage::CalibrationState::kCancelled;
}

}  // namespace

// --- Server-streaming calls -------------------------------------------------

// What ReadSamples and WatchCalibration share: admission, one write at a
// time, cancelling a write the client has not taken for the idle timeout,
// and release on OnDone. A subclass opens in its constructor and then calls
// Begin(); it writes with WriteLocked() and ends with FinishLocked().
template <typename Message>
class SupervisedWriter : public grpc::ServerWriteReactor<Message>, public SupervisedStream {
 public:
  void OnWriteDone(bool ok) override {
    absl::MutexLock lock(&mu_);
    writing_ = false;
    if (!ok) {
      FinishLocked(grpc::Status(grpc::StatusCode::CANCELLED, "client went away"));
      return;
    }
    AfterWriteLocked();
  }

  void OnTick(absl::Time now) override {
    absl::MutexLock lock(&mu_);
    if (finished_) return;
    if (writing_) {
      // The client stopped reading; cancelling fails the write and
      // OnWriteDone(false) then ends the call.
      if (now - write_start_ > service_->streams_.limits().idle_timeout) context_->TryCancel();
      return;
    }
    TickLocked(now);
  }

  void OnDone() override {
    service_->streams_.Release(this);
    delete this;
  }

 protected:
  SupervisedWriter(CalibServiceImpl* service, grpc::CallbackServerContext* context)
      : service_(service), context_(context) {}

  // Admits the stream for the caller's token.
  absl::Status Admit(const Principal& who) { return service_->streams_.Admit(who.token_id, this); }

  // Ends the call with `opened`'s error, or starts it.
  void Begin(const absl::Status& opened) {
    absl::MutexLock lock(&mu_);
    if (!opened.ok()) {
      FinishLocked(ToGrpcStatus(opened));
      return;
    }
    if (!writing_ && !finished_) AfterWriteLocked();
  }

  // The next step after the start and after each completed write.
  virtual void AfterWriteLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) = 0;
  // A tick while no write is in flight.
  virtual void TickLocked(absl::Time now) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {}

  void WriteLocked(const Message* message) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    writing_ = true;
    write_start_ = absl::Now();
    this->StartWrite(message);
  }

  void FinishLocked(grpc::Status status) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    if (finished_) return;
    finished_ = true;
    this->Finish(std::move(status));
  }

  CalibServiceImpl* const service_;
  grpc::CallbackServerContext* const context_;
  absl::Mutex mu_;
  bool writing_ ABSL_GUARDED_BY(mu_) = false;
  bool finished_ ABSL_GUARDED_BY(mu_) = false;
  absl::Time write_start_ ABSL_GUARDED_BY(mu_);
};

// --- ReadSamples ------------------------------------------------------------

// Streams a session's batches as stored: each stored payload is the batch's
// serialized bytes, so it is written as is, never re-serialized. The read
// workers do the storage work, a few batches at a time (opening the session,
// reading a chunk, checking that each payload parses); gRPC's callback
// threads only hand a prepared buffer to the transport, so large downloads
// cannot hold them, and a client that stops reading holds no thread at all.
// No storage connection is held while writing, so slow clients cannot pin
// the reader pool or the WAL. Committed batches never change, so chunked
// reads see the same data one read would.
class ReadSamplesReactor final : public SupervisedWriter<grpc::ByteBuffer> {
 public:
  // `request` is gRPC's until the call ends; the reactor keeps a reference
  // of its own (a ByteBuffer copy shares the slices).
  ReadSamplesReactor(CalibServiceImpl* service, grpc::CallbackServerContext* context,
                     const grpc::ByteBuffer& request)
      : SupervisedWriter(service, context), request_bytes_(request) {
    absl::StatusOr<Principal> who = service_->Authenticate(context_);
    absl::Status admitted = who.ok() ? Admit(*who) : who.status();
    if (admitted.ok()) who_ = *who;
    // Admitted: the first fetch opens the session on a read worker.
    Begin(admitted);
  }

 private:
  // Ends the chunk read by one worker task, whatever the batches' sizes.
  static constexpr int kBatchesPerRead = 8;
  static constexpr int64_t kBytesPerRead = int64_t{4} << 20;

  void AfterWriteLocked() override ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    if (started_) chunk_.pop_front();  // the batch just written
    started_ = true;
    if (!chunk_.empty()) return WriteLocked(&chunk_.front());
    if (last_chunk_) return FinishLocked(grpc::Status::OK);
    service_->read_workers_.Run([this] { Fetch(); });
  }

  // On a read worker, while no write is in flight and no other fetch runs
  // (so it alone uses the fetch state): opens the stream on the first call,
  // reads the next chunk, then writes its first batch or finishes.
  void Fetch() {
    std::deque<grpc::ByteBuffer> chunk;
    absl::Status read = opened_ ? absl::OkStatus() : Open();
    opened_ = true;
    if (read.ok()) read = ReadChunk(chunk);
    const grpc::ByteBuffer* first = nullptr;
    grpc::Status end;
    {
      absl::MutexLock lock(&mu_);
      chunk_ = std::move(chunk);
      last_chunk_ = no_more_;
      // The state as if the call below were made under the lock.
      if (read.ok() && !chunk_.empty()) {
        first = &chunk_.front();
        writing_ = true;
        write_start_ = absl::Now();
      } else {
        end = ToGrpcStatus(read);  // OK: the session has no more batches
        finished_ = true;
      }
    }
    // Outside the lock and the last use of `this`: once the write completes
    // or the call finishes, a gRPC thread may run OnDone and delete it.
    if (first != nullptr) {
      StartWrite(first);
    } else {
      Finish(std::move(end));
    }
  }

  // The checks ReadSamples makes before streaming; sets name_ and next_seq_.
  absl::Status Open() {
    v1::ReadSamplesRequest request;
    if (!grpc::SerializationTraits<v1::ReadSamplesRequest>::Deserialize(&request_bytes_, &request)
             .ok()) {
      return absl::InvalidArgumentError("ReadSamplesRequest does not parse");
    }
    absl::StatusOr<SessionName> name = ParseSessionName(request.session(), "session");
    if (!name.ok()) return name.status();
    if (absl::Status s = Authorize(who_, Action::kReadRobot, name->robot_id); !s.ok()) return s;
    if (request.start_seq() < 0) {
      return absl::InvalidArgumentError(
          absl::StrFormat("start_seq is %d; must be >= 0", request.start_seq()));
    }
    // Existence first, so an unknown session is NOT_FOUND rather than empty.
    absl::StatusOr<storage::SessionRow> session =
        service_->db_->GetSession(name->robot_id, name->session_id);
    if (!session.ok()) return session.status();
    name_ = *name;
    next_seq_ = request.start_seq();
    return absl::OkStatus();
  }

  // The next batches from next_seq_, each checked to parse as a SampleBatch
  // (a stored payload that does not is DATA_LOSS) and sent as stored.
  // A chunk shorter than the limits means the session has no more.
  absl::Status ReadChunk(std::deque<grpc::ByteBuffer>& chunk) {
    absl::Status corrupt;
    int64_t bytes = 0;
    absl::Status read = service_->db_->ReadBatches(
        name_.robot_id, name_.session_id, next_seq_, [&](storage::BatchRow& row) {
          if (!check_.ParseFromString(row.payload)) {
            corrupt = absl::DataLossError(
                absl::StrFormat("batch seq=%d: stored payload is corrupt", row.seq));
            return false;
          }
          next_seq_ = row.seq + 1;
          bytes += static_cast<int64_t>(row.payload.size());
          chunk.push_back(OwningBuffer(std::move(row.payload)));
          return static_cast<int>(chunk.size()) < kBatchesPerRead && bytes < kBytesPerRead;
        });
    if (!read.ok()) return read;
    if (!corrupt.ok()) return corrupt;
    // A full chunk may have more after it (if not, the next one is empty).
    no_more_ = static_cast<int>(chunk.size()) < kBatchesPerRead && bytes < kBytesPerRead;
    return absl::OkStatus();
  }

  // A buffer over `bytes` without copying them.
  static grpc::ByteBuffer OwningBuffer(std::string bytes) {
    auto* owned = new std::string(std::move(bytes));
    grpc::Slice slice(
        owned->data(), owned->size(), [](void* p) { delete static_cast<std::string*>(p); },
        owned);
    return grpc::ByteBuffer(&slice, 1);
  }

  Principal who_;
  // The fetch state: used only by Fetch(), one at a time.
  grpc::ByteBuffer request_bytes_;
  bool opened_ = false;
  bool no_more_ = false;  // the last chunk read was the session's end
  SessionName name_;
  int64_t next_seq_ = 0;
  v1::SampleBatch check_;  // reused by the parse check
  // The stream state.
  bool started_ ABSL_GUARDED_BY(mu_) = false;
  std::deque<grpc::ByteBuffer> chunk_ ABSL_GUARDED_BY(mu_);
  bool last_chunk_ ABSL_GUARDED_BY(mu_) = false;
};

grpc::ServerWriteReactor<grpc::ByteBuffer>* CalibServiceImpl::ReadSamples(
    grpc::CallbackServerContext* context, const grpc::ByteBuffer* request) {
  return new ReadSamplesReactor(this, context, *request);
}

// --- WatchCalibration -------------------------------------------------------

// One message per change of state, stage or progress; the last one is
// terminal. Between changes the supervisor's ticks poll the stored row: at
// once when the job pool's change counter moved, and every few seconds
// regardless, so a job finished by another process is seen too.
class WatchReactor final : public SupervisedWriter<v1::Calibration> {
 public:
  WatchReactor(CalibServiceImpl* service, grpc::CallbackServerContext* context,
               const v1::WatchCalibrationRequest& request)
      : SupervisedWriter(service, context) {
    Begin(Open(request));
  }

 private:
  static constexpr absl::Duration kPollEvery = absl::Seconds(2);

  absl::Status Open(const v1::WatchCalibrationRequest& request) {
    Principal who;
    absl::StatusOr<CalibrationName> name =
        service_->AuthorizeCalibration(context_, request.name(), "name", Action::kReadRobot,
                                       &who);
    if (!name.ok()) return name.status();
    name_ = *name;
    return Admit(who);
  }

  uint64_t JobsVersion() const {
    return service_->jobs_ != nullptr ? service_->jobs_->version() : 0;
  }

  void AfterWriteLocked() override ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    if (sent_terminal_) return FinishLocked(grpc::Status::OK);
    PollLocked(absl::Now());
  }

  void TickLocked(absl::Time now) override ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    if (service_->shutting_down_.load()) {
      return FinishLocked(grpc::Status(grpc::StatusCode::UNAVAILABLE,
                                       "server shutting down; watch again after it restarts"));
    }
    if (JobsVersion() != seen_version_ || now - last_poll_ > kPollEvery) PollLocked(now);
  }

  void PollLocked(absl::Time now) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    // Read the counter first: a change after it is seen by the next tick.
    seen_version_ = JobsVersion();
    last_poll_ = now;
    absl::StatusOr<storage::CalibrationRow> row =
        service_->db_->GetCalibration(name_.robot_id, name_.calibration_id);
    if (!row.ok()) return FinishLocked(ToGrpcStatus(row.status()));
    const std::string fingerprint = absl::StrFormat("%d|%d|%.4f", static_cast<int>(row->state),
                                                    static_cast<int>(row->stage), row->progress);
    if (fingerprint == last_fingerprint_) return;
    absl::StatusOr<v1::Calibration> c = service_->ToCalibration(*row);
    if (!c.ok()) return FinishLocked(ToGrpcStatus(c.status()));
    message_ = std::move(*c);
    last_fingerprint_ = fingerprint;
    sent_terminal_ = Terminal(row->state);
    WriteLocked(&message_);
  }

  CalibrationName name_;
  v1::Calibration message_ ABSL_GUARDED_BY(mu_);
  std::string last_fingerprint_ ABSL_GUARDED_BY(mu_);
  uint64_t seen_version_ ABSL_GUARDED_BY(mu_) = 0;
  absl::Time last_poll_ ABSL_GUARDED_BY(mu_);
  bool sent_terminal_ ABSL_GUARDED_BY(mu_) = false;
};

grpc::ServerWriteReactor<v1::Calibration>* CalibServiceImpl::WatchCalibration(
    grpc::CallbackServerContext* context, const v1::WatchCalibrationRequest* request) {
  return new WatchReactor(this, context, *request);
}

}  // namespace calib::server

