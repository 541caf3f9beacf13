#include "client/uploader.h"

#include <grpcpp/client_context.h>

#include <algorithm>
#include <condition_variable>
#include <deque>
#include <mutex>
#include <thread>

#include "absl/strings/str_cat.h"
#include "client/client.h"

namespace calib::client {
namespace {

// What the uploader remembers about a batch until its ack arrives.
struct InFlight {
  int64_t seq;
  int64_t bytes;
  int64_t mocap_frames;
  int64_t sensor_samples;
};

}  // namespace

Uploader::Uploader(calib::v1::CalibService::StubInterface* stub, UploadOptions options)
    : stub_(stub), options_(std::move(options)) {
  options_.window = std::max(1, options_.window);
  options_.max_attempts = std::max(1, options_.max_attempts);
}

absl::StatusOr<calib::v1::UploadStatus> Uploader::Status(const std::string& session) {
  grpc::ClientContext context;
  SetTimeout(&context, options_.status_timeout);
  calib::v1::GetUploadStatusRequest request;
  request.set_session(session);
  calib::v1::UploadStatus status;
  absl::Status rpc = ToAbslStatus(stub_->GetUploadStatus(&context, request, &status));
  if (!rpc.ok()) return rpc;
  return status;
}

absl::StatusOr<UploadResult> Uploader::Upload(
    const std::string& session, int64_t num_batches,
    const std::function<calib::v1::SampleBatch(int64_t)>& make_batch) {
  const absl::Time started = absl::Now();
  UploadResult result;
  UploadProgress progress;
  progress.total_batches = num_batches;
  absl::Duration backoff = options_.retry_backoff;
  int64_t initial_mocap_frames = 0;
  int64_t initial_sensor_samples = 0;
  int64_t initial_next_seq = 0;

  for (int attempt = 1;; ++attempt) {
    result.attempts = attempt;
    // Ask what is committed: the totals before this upload (first attempt),
    // and where to continue (with resume, or after a dropped connection).
    absl::StatusOr<calib::v1::UploadStatus> status = Status(session);
    if (!status.ok()) {
      if (status.status().code() == absl::StatusCode::kUnavailable &&
          attempt < options_.max_attempts) {
        absl::SleepFor(backoff);
        backoff *= 2;
        continue;
      }
      return status.status();
    }
    const bool continuing = options_.resume || attempt > 1;
    if (continuing && status->next_seq() > num_batches) {
      return absl::FailedPreconditionError(absl::StrCat(
          session, " already holds ", status->next_seq(), " batches but this upload has only ",
          num_batches, " (different files or --batch-frames than the first upload?)"));
    }
    if (attempt == 1) {
      initial_mocap_frames = status->mocap_frames();
      initial_sensor_samples = status->sensor_samples();
      initial_next_seq = status->next_seq();
      result.session_mocap_frames = status->mocap_frames();
      result.session_sensor_samples = status->sensor_samples();
    }
    if (continuing && status->next_seq() == num_batches &&
        status->state() == calib::v1::Session::SEALED) {
      // Complete and read-only: nothing to send, nothing would be accepted.
      result.first_seq = num_batches;
      break;
    }
    // Start one batch before what the server has, so that the overlap is
    // checked as a duplicate.
    const int64_t start = continuing ? std::max<int64_t>(0, status->next_seq() - 1) : 0;
    if (attempt == 1) {
      result.first_seq = start;
      progress.first_seq = start;
      progress.next_seq = start;
    }
    if (start >= num_batches) break;  // Nothing at all to upload.

    absl::Status stream_status =
        Stream(session, start, num_batches, make_batch, started, &progress, &result);
    if (stream_status.ok()) break;
    if (stream_status.code() != absl::StatusCode::kUnavailable ||
        attempt >= options_.max_attempts) {
      // Say what this call stored (its acks, not the session's total: a
      // refused upload into a session that held the batches already stored
      // nothing), and what the session held before it.
      std::string summary =
          absl::StrCat(" (this upload committed ", result.acked_batches - result.duplicates,
                       " of its ", num_batches, " batches");
      if (initial_next_seq > 0) {
        absl::StrAppend(&summary, "; the session held ", initial_next_seq, " before it");
      }
      return absl::Status(stream_status.code(),
                          absl::StrCat(stream_status.message(), summary, ")"));
    }
    absl::SleepFor(backoff);
    backoff *= 2;
  }
  // What this upload stored: the server's totals moved by at least what the
  // non-duplicate acks carried (more when an ack was lost to a dropped
  // connection and the re-sent batch came back as a duplicate).
  result.committed_mocap_frames =
      std::max(result.committed_mocap_frames, result.session_mocap_frames - initial_mocap_frames);
  result.committed_sensor_samples = std::max(
      result.committed_sensor_samples, result.session_sensor_samples - initial_sensor_samples);
  result.elapsed = absl::Now() - started;
  return result;
}

absl::Status Uploader::Stream(const std::string& session, int64_t start, int64_t end,
                              const std::function<calib::v1::SampleBatch(int64_t)>& make_batch,
                              absl::Time started, UploadProgress* progress, UploadResult* result) {
  grpc::ClientContext context;
  std::unique_ptr<grpc::ClientReaderWriterInterface<calib::v1::UploadSamplesRequest,
                                                    calib::v1::UploadSamplesResponse>>
      stream = stub_->UploadSamples(&context);

  // A watchdog cancels the stream when acks stop coming, since a blocking
  // Read() has no timeout of its own.
  std::mutex watchdog_mu;
  std::condition_variable watchdog_cv;
  int64_t acks_seen = 0;
  bool stream_done = false;
  bool timed_out = false;
  std::thread watchdog([&] {
    std::unique_lock<std::mutex> lock(watchdog_mu);
    while (!stream_done) {
      const int64_t before = acks_seen;
      if (!watchdog_cv.wait_for(lock, absl::ToChronoNanoseconds(options_.ack_timeout),
                                [&] { return stream_done || acks_seen != before; })) {
        timed_out = true;
        context.TryCancel();
        return;
      }
    }
  });
  auto stop_watchdog = [&] {
    {
      std::lock_guard<std::mutex> lock(watchdog_mu);
      stream_done = true;
    }
    watchdog_cv.notify_all();
    watchdog.join();
  };

  // One thread alternates: fill the window with writes, then block on the
  // next ack. Acks are tiny, so the server never blocks on unread acks while
  // this thread writes at most `window` batches ahead. (calibd sends acks as
  // it reads further batches or when its own window of 8 fills, so a smaller
  // window here would leave both sides waiting until the watchdog fires.)
  std::deque<InFlight> in_flight;
  int64_t next_to_send = start;
  int64_t next_ack = start;
  bool writes_open = true;
  while (next_ack < end) {
    while (writes_open && next_to_send < end &&
           next_to_send - next_ack < static_cast<int64_t>(options_.window)) {
      calib::v1::UploadSamplesRequest request;
      if (next_to_send == start) request.set_session(session);
      *request.mutable_batch() = make_batch(next_to_send);
      request.mutable_batch()->set_seq(next_to_send);
      in_flight.push_back({next_to_send, static_cast<int64_t>(request.ByteSizeLong()),
                           request.batch().mocap().timestamps_s_size(),
                           request.batch().sensors().timestamps_s_size()});
      if (!stream->Write(request)) {
        writes_open = false;  // The stream is broken; Finish() says why.
        break;
      }
      ++next_to_send;
      if (next_to_send == end) {
        stream->WritesDone();
        writes_open = false;
      }
    }
    calib::v1::UploadSamplesResponse ack;
    if (!stream->Read(&ack)) break;
    {
      std::lock_guard<std::mutex> lock(watchdog_mu);
      ++acks_seen;
    }
    watchdog_cv.notify_all();
    if (in_flight.empty() || ack.seq() != next_ack) {
      stop_watchdog();
      context.TryCancel();
      stream->Finish();
      return absl::DataLossError(
          absl::StrCat("server acknowledged batch ", ack.seq(), ", expected ", next_ack));
    }
    const InFlight batch = in_flight.front();
    in_flight.pop_front();
    ++next_ack;
    ++result->acked_batches;
    if (ack.duplicate()) {
      ++result->duplicates;
    } else {
      result->committed_mocap_frames += batch.mocap_frames;
      result->committed_sensor_samples += batch.sensor_samples;
    }
    result->session_mocap_frames = ack.mocap_frames();
    result->session_sensor_samples = ack.sensor_samples();

    progress->next_seq = next_ack;
    progress->acked_batches = result->acked_batches;
    progress->duplicates = result->duplicates;
    progress->acked_bytes += batch.bytes;
    progress->session_mocap_frames = ack.mocap_frames();
    progress->session_sensor_samples = ack.sensor_samples();
    progress->elapsed = absl::Now() - started;
    if (options_.on_progress) options_.on_progress(*progress);
  }

  stop_watchdog();
  absl::Status status = ToAbslStatus(stream->Finish());
  if (timed_out) {
    return absl::DeadlineExceededError(absl::StrCat("no acknowledgement from the server for ",
                                                    absl::FormatDuration(options_.ack_timeout),
                                                    " while waiting for batch ", next_ack));
  }
  if (!status.ok()) return status;
  if (next_ack < end) {
    return absl::DataLossError(
        absl::StrCat("server ended the upload after batch ", next_ack - 1, " without an error"));
  }
  return absl::OkStatus();
}

}  // namespace calib::client
