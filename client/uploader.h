// Streaming sample batches into a session (CalibService.UploadSamples).
//
// Contract:
//   - Batches are numbered 0..num_batches-1 and produced on demand by
//     `make_batch(seq)`, which must return the same batch for the same seq
//     every time (SampleBatcher does): re-sent batches are then recognised by
//     the server as duplicates.
//   - At most `window` batches are in flight (sent, not yet acknowledged).
//     The server acknowledges each batch after it is durably committed, in
//     order; acks must carry the expected seq, or the upload fails with
//     DATA_LOSS.
//   - Every upload first asks GetUploadStatus what the session holds (this
//     also checks the session and the token before streaming).
//   - Without `resume`, every batch from seq 0 is sent; batches the session
//     already holds come back as duplicates and store nothing. With `resume`,
//     the upload asks GetUploadStatus where to continue and starts one batch
//     before `next_seq`, so the server checks (as a duplicate) that these are
//     the same batches it already has; a different file or batch size fails
//     there instead of appending mismatched data.
//   - When the connection drops (UNAVAILABLE), the upload resumes the same way,
//     up to `max_attempts` streams in all, waiting `retry_backoff` (doubling)
//     between them. Any other error ends the upload with the server's status.
//   - A stream without any ack for `ack_timeout` is cancelled: the upload
//     fails with DEADLINE_EXCEEDED and can be resumed.
//   - `on_progress` runs on the calling thread after every ack.
//
// Example:
//   SampleBatcher batcher(&mocap, &sensors);
//   UploadOptions options;
//   options.resume = true;
//   options.on_progress = [](const UploadProgress& p) { ... };
//   Uploader uploader(&connection->calib(), options);
//   absl::StatusOr<UploadResult> result = uploader.Upload(
//       "robots/hand-1/sessions/s1", batcher.num_batches(),
//       [&](int64_t seq) { return batcher.Batch(seq); });
#ifndef CALIB_CLIENT_UPLOADER_H_
#define CALIB_CLIENT_UPLOADER_H_

#include <cstdint>
#include <functional>
#include <string>

#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "calib/v1/calib_service.grpc.pb.h"

namespace calib::client {

struct UploadProgress {
  // Seq range of this upload: [first_seq, total_batches).
  int64_t first_seq = 0;
  int64_t total_batches = 0;
  // The seq the next ack will carry: batches below it are committed.
  int64_t next_seq = 0;
  // Acks received in this upload, and how many of them were duplicates.
  int64_t acked_batches = 0;
  int64_t duplicates = 0;
  // Encoded bytes of the acknowledged batches.
  int64_t acked_bytes = 0;
  // Session totals after the latest ack.
  int64_t session_mocap_frames = 0;
  int64_t session_sensor_samples = 0;
  // Since Upload() started.
  absl::Duration elapsed;
};

struct UploadResult {
  // First seq this upload sent (0, or where it resumed).
  int64_t first_seq = 0;
  int64_t acked_batches = 0;
  int64_t duplicates = 0;
  // Frames and samples stored by this upload (acked, not duplicate).
  int64_t committed_mocap_frames = 0;
  int64_t committed_sensor_samples = 0;
  // Session totals at the end.
  int64_t session_mocap_frames = 0;
  int64_t session_sensor_samples = 0;
  // Streams opened (1 unless the connection dropped).
  int attempts = 0;
  absl::Duration elapsed;
};

struct UploadOptions {
  // Maximum batches sent but not yet acknowledged (>= 1). Keep it at least
  // the server's own window (calibd: 8): calibd may hold acks until that many
  // batches are in flight.
  int window = 8;
  bool resume = false;
  int max_attempts = 3;
  absl::Duration retry_backoff = absl::Seconds(1);
  // Deadline of each GetUploadStatus call.
  absl::Duration status_timeout = absl::Seconds(30);
  // A stream that gets no ack for this long is cancelled and the upload fails
  // with DEADLINE_EXCEEDED (a stalled server never hangs the client).
  absl::Duration ack_timeout = absl::Seconds(60);
  std::function<void(const UploadProgress&)> on_progress;
};

class Uploader {
 public:
  // `stub` is borrowed; its channel should carry the token (CreateChannel).
  Uploader(calib::v1::CalibService::StubInterface* stub, UploadOptions options);

  // Uploads batches [0, num_batches) into `session` (a full resource name).
  absl::StatusOr<UploadResult> Upload(
      const std::string& session, int64_t num_batches,
      const std::function<calib::v1::SampleBatch(int64_t)>& make_batch);

 private:
  // One UploadSamples stream sending [start, end); updates `progress` and
  // `result` per ack.
  absl::Status Stream(const std::string& session, int64_t start, int64_t end,
                      const std::function<calib::v1::SampleBatch(int64_t)>& make_batch,
                      absl::Time started, UploadProgress* progress, UploadResult* result);

  // GetUploadStatus, with this upload's deadline.
  absl::StatusOr<calib::v1::UploadStatus> Status(const std::string& session);

  calib::v1::CalibService::StubInterface* stub_;
  UploadOptions options_;
};

}  // namespace calib::client

#endif  // CALIB_CLIENT_UPLOADER_H_
