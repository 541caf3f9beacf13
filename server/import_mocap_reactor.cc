// ImportMocap on gRPC's callback API: a C3D file arrives in chunks, is read,
// mapped to the robot's markers and split into batches by the readers
// calibctl uses (formats/), each batch is checked as an uploaded one is, and
// all of them are appended to the session as one storage AppendChain.
//
// Threads, as for UploadSamples (upload_reactor.cc): gRPC's callback threads
// only append chunks; the conversion runs on an upload worker; commits call
// back on the storage writer; the StreamSupervisor ticks the stream (idle
// and shutdown while the file arrives). No thread waits on the client.
// State is guarded by one mutex, never held while calling into storage or
// finishing the call.
//
// Nothing is stored unless the whole file reads, maps and checks. Past that
// point the batches are queued at once; if storage refuses one (e.g. a seq
// clash with a concurrent upload), the chain stores nothing after it, and
// the error says which of this import's batches are stored and how to
// complete it (repeat the import with the same start_seq: stored batches
// come back as duplicates).
#include <deque>
#include <optional>
#include <vector>

#include "absl/strings/str_format.h"
#include "absl/synchronization/mutex.h"
#include "calib/io/c3d.h"
#include "formats/batching.h"
#include "formats/c3d_mocap.h"
#include "server/calib_service.h"
#include "server/resource_names.h"
#include "server/status_convert.h"

namespace calib::server {
namespace {

constexpr int64_t kMaxFramesPerBatch = 100000;

v1::ImportMocapResponse::MarkerMatch::By ToProto(formats::C3dMarkerMatch::By by) {
  switch (by) {
    case formats::C3dMarkerMatch::By::kLabel:
      return v1::ImportMocapResponse::MarkerMatch::MOCAP_LABEL;
    case formats::C3dMarkerMatch::By::kIndex:
      return v1::ImportMocapResponse::MarkerMatch::MOCAP_INDEX;
    case formats::C3dMarkerMatch::By::kId:
      return v1::ImportMocapResponse::MarkerMatch::ID;
  }
  return v1::ImportMocapResponse::MarkerMatch::BY_UNSPECIFIED;
}

// The first message's options, checked before any byte of the file is kept.
absl::Status CheckOptions(const v1::ImportMocapRequest& r) {
  if (r.format() != v1::ImportMocapRequest::C3D) {
    return absl::InvalidArgumentError(
        absl::StrFormat("format: %s; the formats ImportMocap reads are: C3D",
                        v1::ImportMocapRequest::Format_Name(r.format())));
  }
  if (r.file_name().size() > 256) {
    return absl::InvalidArgumentError("file_name: longer than 256 characters");
  }
  if (r.has_start_seq() && r.start_seq() < 0) {
    return absl::InvalidArgumentError(
        absl::StrFormat("start_seq: %d; must be >= 0 (or unset: the session's next_seq)",
                        r.start_seq()));
  }
  if (r.mocap_frames_per_batch() < 0 || r.mocap_frames_per_batch() > kMaxFramesPerBatch) {
    return absl::InvalidArgumentError(
        absl::StrFormat("mocap_frames_per_batch: %d; must be 1..%d (0: the default %d)",
                        r.mocap_frames_per_batch(), kMaxFramesPerBatch,
                        formats::kDefaultMocapFramesPerBatch));
  }
  return absl::OkStatus();
}

std::string MegabytesOf(int64_t bytes) { return absl::StrFormat("%.1f MB", bytes / 1048576.0); }

}  // namespace

class ImportMocapReactor final : public grpc::ServerReadReactor<v1::ImportMocapRequest>,
                                 public SupervisedStream {
 public:
  ImportMocapReactor(CalibServiceImpl* service, grpc::CallbackServerContext* context,
                     v1::ImportMocapResponse* response)
      : service_(service), context_(context), response_(response), last_progress_(absl::Now()) {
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
    admitted_ = true;
    absl::MutexLock lock(&mu_);
    reading_ = true;
    StartRead(&request_);
  }

  void OnReadDone(bool ok) override {
    std::optional<grpc::Status> finish;
    bool convert = false;
    {
      absl::MutexLock lock(&mu_);
      reading_ = false;
      last_progress_ = absl::Now();
      if (finished_) return;
      if (ok) {
        if (absl::Status s = Accept(); !s.ok()) {
          rejected_ = s;
        } else {
          reading_ = true;
          StartRead(&request_);
          return;
        }
      } else if (context_->IsCancelled()) {
        rejected_ = absl::CancelledError("the import was cancelled; nothing is stored");
      } else if (!header_.has_value()) {
        rejected_ = absl::InvalidArgumentError(
            "session: missing; the stream ended before its first message");
      } else {
        converting_ = true;
        convert = true;
      }
      finish = FinishNowLocked();
    }
    if (convert) {
      service_->upload_workers_.Run([this] { Convert(); });
      return;
    }
    FinishIf(finish);
  }

  void OnTick(absl::Time now) override {
    std::optional<grpc::Status> finish;
    {
      absl::MutexLock lock(&mu_);
      // Once the file is in, the server is working, not the client.
      if (finished_ || !reading_) return;
      if (service_->shutting_down_.load()) {
        rejected_ = absl::UnavailableError(
            "calibd is shutting down; nothing of this import is stored; repeat it against the "
            "restarted server");
      } else if (now - last_progress_ > service_->streams_.limits().idle_timeout) {
        rejected_ = absl::UnavailableError(absl::StrFormat(
            "import idle for %s, the limit (--stream-idle-timeout-s); nothing is stored",
            absl::FormatDuration(service_->streams_.limits().idle_timeout)));
      }
      finish = FinishNowLocked();
    }
    FinishIf(finish);
  }

  void OnDone() override {
    service_->import_bytes_.fetch_sub(held_bytes_);
    if (admitted_) service_->streams_.Release(this);
    delete this;
  }

 private:
  // A message just read: the first one sets up the import; every one's chunk
  // is kept, within the per-file and server-wide byte budgets.
  absl::Status Accept() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    std::string chunk = std::move(*request_.mutable_chunk());
    request_.clear_chunk();
    if (!header_.has_value()) {
      absl::StatusOr<SessionName> name = ParseSessionName(request_.session(), "session");
      if (!name.ok()) return name.status();
      if (absl::Status s = Authorize(who_, Action::kWriteSession, name->robot_id); !s.ok()) {
        return s;
      }
      if (absl::Status s = CheckOptions(request_); !s.ok()) return s;
      name_ = *name;
      header_ = request_;
    } else if (!request_.session().empty() &&
               request_.session() != SessionResourceName(name_.robot_id, name_.session_id)) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "session: %s differs from the import's session \"%s\"",
          QuoteForError(request_.session()),
          SessionResourceName(name_.robot_id, name_.session_id)));
    }
    const int64_t size = static_cast<int64_t>(chunk.size());
    const int64_t limit = service_->options_.max_import_bytes;
    if (static_cast<int64_t>(file_.size()) + size > limit) {
      return absl::ResourceExhaustedError(absl::StrFormat(
          "chunk: the file is over %s, the limit (--max-import-mb); nothing is stored",
          MegabytesOf(limit)));
    }
    // The server-wide budget: every import in progress holds its bytes.
    if (service_->import_bytes_.fetch_add(size) + size > limit) {
      service_->import_bytes_.fetch_sub(size);
      return absl::ResourceExhaustedError(absl::StrFormat(
          "chunk: imports in progress hold %s of the %s the server allows at once "
          "(--max-import-mb); nothing is stored; retry when they are done",
          MegabytesOf(service_->import_bytes_.load()), MegabytesOf(limit)));
    }
    held_bytes_ += size;
    file_.append(chunk);
    request_.Clear();
    return absl::OkStatus();
  }

  // On an upload worker: reads, maps, batches and checks the whole file,
  // then queues every batch to storage.
  void Convert() {
    absl::StatusOr<std::vector<storage::BatchRow>> rows = Prepare();
    if (!rows.ok()) {
      std::optional<grpc::Status> finish;
      {
        absl::MutexLock lock(&mu_);
        converting_ = false;
        rejected_ = rows.status();
        finish = FinishNowLocked();
      }
      FinishIf(finish);
      return;
    }
    {
      absl::MutexLock lock(&mu_);
      pending_ = static_cast<int>(rows->size());
      // Counted with the uploads' bytes in flight, so that they wait behind
      // a large import rather than pile more onto the storage queue.
      for (const storage::BatchRow& row : *rows) {
        pending_bytes_.push_back(static_cast<int64_t>(row.payload.size()));
        service_->inflight_bytes_.fetch_add(pending_bytes_.back());
      }
    }
    // Outside the lock: a malformed row calls back at once, on this thread.
    for (storage::BatchRow& row : *rows) {
      service_->db_->AppendBatch(
          std::move(row), chain_,
          [this](absl::StatusOr<storage::AppendResult> result) { OnCommitted(std::move(result)); });
    }
    std::optional<grpc::Status> finish;
    {
      absl::MutexLock lock(&mu_);
      converting_ = false;
      finish = FinishNowLocked();
    }
    FinishIf(finish);
  }

  // The checked rows to store, and the response's description of the file.
  // Runs while converting_, the only user of file_ and header_ then.
  absl::StatusOr<std::vector<storage::BatchRow>> Prepare() {
    absl::StatusOr<v1::Robot> robot = service_->LoadRobot(name_.robot_id);
    if (!robot.ok()) return robot.status();
    absl::StatusOr<storage::SessionRow> session =
        service_->db_->GetSession(name_.robot_id, name_.session_id);
    if (!session.ok()) return session.status();
    const std::string full_name = SessionResourceName(name_.robot_id, name_.session_id);
    if (session->state == storage::SessionState::kSealed) {
      return absl::FailedPreconditionError(
          absl::StrFormat("session \"%s\" is sealed; imports are refused", full_name));
    }
    const std::string file_name = header_->file_name().empty() ? "mocap.c3d" : header_->file_name();
    absl::StatusOr<io::C3dFile> c3d = io::ReadC3d(file_, file_name);
    if (!c3d.ok()) return c3d.status();
    // The points are copied into the table; the file's bytes are not needed.
    std::string().swap(file_);
    absl::StatusOr<formats::C3dMocap> mocap = formats::MapC3dToMarkers(
        *c3d, formats::MarkerSources(robot->config()), file_name,
        {.allow_missing_markers = header_->allow_missing_markers()});
    if (!mocap.ok()) return mocap.status();
    const double rate_hz = c3d->rate_hz;
    c3d = io::C3dFile{};

    int64_t start_seq = header_->has_start_seq() ? header_->start_seq() : -1;
    if (start_seq < 0) {
      absl::StatusOr<storage::UploadStatusRow> status =
          service_->db_->GetUploadStatus(name_.robot_id, name_.session_id);
      if (!status.ok()) return status.status();
      start_seq = status->next_seq;
    }
    const int64_t per_batch = header_->mocap_frames_per_batch() > 0
                                  ? header_->mocap_frames_per_batch()
                                  : formats::kDefaultMocapFramesPerBatch;
    formats::SampleBatcher batcher(&mocap->table, nullptr, per_batch);
    BatchChecker checker(robot->config(), service_->options_.limits);
    std::vector<storage::BatchRow> rows;
    rows.reserve(batcher.num_batches());
    for (int64_t i = 0; i < batcher.num_batches(); ++i) {
      v1::SampleBatch batch = batcher.Batch(i);
      batch.set_seq(start_seq + i);
      if (absl::Status s = checker.Check(batch); !s.ok()) {
        return absl::Status(s.code(), absl::StrFormat("%s (frames %d..%d of %s); nothing is stored",
                                                      s.message(), batcher.MocapRange(i).begin,
                                                      batcher.MocapRange(i).end - 1, file_name));
      }
      std::string payload = batch.SerializeAsString();
      rows.push_back(ToBatchRow(name_.robot_id, name_.session_id, batch, std::move(payload),
                                checker));
    }
    if (rows.empty()) {
      return absl::InvalidArgumentError(
          absl::StrFormat("%s: no frames to import; nothing is stored", file_name));
    }

    const formats::MocapTable& table = mocap->table;
    response_->set_session(full_name);
    response_->set_first_seq(start_seq);
    response_->set_mocap_frames(table.frames());
    response_->set_rate_hz(rate_hz);
    response_->set_first_timestamp_s(table.timestamps_s.front());
    response_->set_last_timestamp_s(table.timestamps_s.back());
    for (const formats::C3dMarkerMatch& m : mocap->matches) {
      v1::ImportMocapResponse::MarkerMatch* match = response_->add_matches();
      match->set_marker_id(m.marker_id);
      match->set_point(m.point + 1);
      match->set_label(m.label);
      match->set_by(ToProto(m.by));
      match->set_ignoring_case(m.ignoring_case);
    }
    for (const std::string& missing : mocap->missing) response_->add_missing_markers(missing);
    response_->set_unmapped_points(mocap->unmapped_points);
    return rows;
  }

  // On the storage writer (or inline for a malformed row).
  void OnCommitted(absl::StatusOr<storage::AppendResult> result) {
    std::optional<grpc::Status> finish;
    {
      absl::MutexLock lock(&mu_);
      --pending_;
      // Commits complete in queue order: this is the oldest pending batch.
      service_->inflight_bytes_.fetch_sub(pending_bytes_.front());
      pending_bytes_.pop_front();
      last_progress_ = absl::Now();
      if (!failure_.ok()) {
        // The chain stored nothing after the refusal.
      } else if (!result.ok()) {
        failure_ = result.status();
      } else {
        ++stored_;
        if (result->duplicate) ++duplicates_;
        next_seq_ = result->seq + 1;
        response_->set_session_mocap_frames(result->mocap_frames);
        response_->set_session_sensor_samples(result->sensor_samples);
      }
      finish = FinishNowLocked();
    }
    FinishIf(finish);
  }

  // The status to finish with once the import is over and nothing of it is
  // in flight; marks the call finished. The caller passes it to FinishIf
  // after releasing mu_.
  std::optional<grpc::Status> FinishNowLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    if (finished_ || converting_ || pending_ > 0) return std::nullopt;
    if (rejected_.ok() && failure_.ok() && stored_ == 0) return std::nullopt;  // not over yet
    finished_ = true;
    if (!rejected_.ok()) return ToGrpcStatus(rejected_);
    if (!failure_.ok()) {
      const int64_t first = response_->first_seq();
      std::string stored =
          stored_ == 0 ? "none of this import's batches is stored"
                       : absl::StrFormat("this import's batches seq %d..%d are stored", first,
                                         first + stored_ - 1);
      return ToGrpcStatus(absl::Status(
          failure_.code(),
          absl::StrFormat("%s; %s; repeating the import with start_seq=%d completes it",
                          failure_.message(), stored, first)));
    }
    response_->set_next_seq(next_seq_);
    response_->set_batches(stored_);
    response_->set_duplicate_batches(duplicates_);
    return grpc::Status::OK;
  }

  // Finish outside mu_, as the caller's last use of this object.
  void FinishIf(const std::optional<grpc::Status>& status) ABSL_LOCKS_EXCLUDED(mu_) {
    if (status.has_value()) Finish(*status);
  }

  CalibServiceImpl* const service_;
  grpc::CallbackServerContext* const context_;
  v1::ImportMocapResponse* const response_;
  Principal who_;
  bool admitted_ = false;
  const std::shared_ptr<storage::AppendChain> chain_ = std::make_shared<storage::AppendChain>();

  // Filled while reading (under mu_), then used by Convert while converting_.
  v1::ImportMocapRequest request_;
  std::optional<v1::ImportMocapRequest> header_;  // the first message, without its chunk
  SessionName name_;
  std::string file_;
  int64_t held_bytes_ = 0;  // of the server-wide import budget, released in OnDone

  absl::Mutex mu_;
  bool reading_ ABSL_GUARDED_BY(mu_) = false;
  bool converting_ ABSL_GUARDED_BY(mu_) = false;
  bool finished_ ABSL_GUARDED_BY(mu_) = false;
  int pending_ ABSL_GUARDED_BY(mu_) = 0;  // queued to storage, not yet committed
  std::deque<int64_t> pending_bytes_ ABSL_GUARDED_BY(mu_);  // their payload sizes, in order
  int64_t stored_ ABSL_GUARDED_BY(mu_) = 0;
  int64_t duplicates_ ABSL_GUARDED_BY(mu_) = 0;
  int64_t next_seq_ ABSL_GUARDED_BY(mu_) = 0;
  absl::Status rejected_ ABSL_GUARDED_BY(mu_);  // refused before anything was queued
  absl::Status failure_ ABSL_GUARDED_BY(mu_);   // refused by storage
  absl::Time last_progress_ ABSL_GUARDED_BY(mu_);
};

grpc::ServerReadReactor<v1::ImportMocapRequest>* CalibServiceImpl::ImportMocap(
    grpc::CallbackServerContext* context, v1::ImportMocapResponse* response) {
  return new ImportMocapReactor(this, context, response);
}

}  // namespace calib::server
