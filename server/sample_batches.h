// Checking an uploaded SampleBatch against its robot's config, and the
// per-batch summaries that session statistics are aggregated from.
//
// Only what can be judged from the batch alone is checked here (value counts,
// NaN/inf, known marker ids and joints, timestamps within the batch, size)
// and the physical bounds the robot config declares (InputBounds): raw counts
// within each sensor's ADC range, visible markers within the mocap workspace,
// timestamps within the clock bounds.
// Order against batches already stored (seq gaps, timestamps going backwards
// across batches, sealed sessions) is checked by storage, inside the commit.
//
// Example:
//   BatchChecker checker(robot.config(), {.max_batch_bytes = 16 << 20});
//   if (absl::Status s = checker.Check(batch); !s.ok()) return s;  // names batch, index, field
//   internal::BatchSummary summary = checker.Summarize(batch);
#ifndef CALIB_SERVER_SAMPLE_BATCHES_H_
#define CALIB_SERVER_SAMPLE_BATCHES_H_

#include <cstdint>
#include <string>
#include <vector>

#include <google/protobuf/io/zero_copy_stream.h>

#include "absl/container/flat_hash_map.h"
#include "absl/container/flat_hash_set.h"
#include "absl/status/status.h"
#include "calib/internal/batch_summary.pb.h"
#include "calib/v1/calib_service.pb.h"
#include "calib/v1/robot.pb.h"
#include "storage/database.h"
#include "calib/v1/session.pb.h"

namespace calib::server {

// The upload bounds of a robot config, with the defaults robot.proto documents
// for unset fields filled in. Assumes a config ValidateRobotConfig accepted.
struct InputBounds {
  static constexpr double kDefaultRawMin = 0;
  static constexpr double kDefaultRawMax = 4095;  // 12-bit ADC
  static constexpr double kDefaultWorkspaceRadiusM = 10;
  static constexpr double kDefaultMinTimestampS = -60;
  static constexpr double kDefaultMaxTimestampS = 24 * 3600;

  struct RawRange {
    double min = kDefaultRawMin;
    double max = kDefaultRawMax;
  };
  // By joint name.
  absl::flat_hash_map<std::string, RawRange> raw;
  double workspace_center_m[3] = {0, 0, 0};
  double workspace_radius_m = kDefaultWorkspaceRadiusM;
  double min_timestamp_s = kDefaultMinTimestampS;
  double max_timestamp_s = kDefaultMaxTimestampS;

  static InputBounds FromConfig(const calib::v1::RobotConfig& config);
};

struct BatchLimits {
  // A batch's serialized size may not exceed this (RESOURCE_EXHAUSTED).
  int64_t max_batch_bytes = 16 << 20;
};

class BatchChecker {
 public:
  BatchChecker(const calib::v1::RobotConfig& config, BatchLimits limits);

  // OK, RESOURCE_EXHAUSTED (too big, with the limit) or INVALID_ARGUMENT
  // naming the batch seq, the index and the field; for a value outside its
  // bound also the joint or marker, the value and the bound, e.g.
  //   batch seq=3: sensors.raw[17] (sample 2, joint "FFJ3") is 5000; outside
  //   the sensor's raw range 0..4095 (config.sensors[].raw_range)
  absl::Status Check(const calib::v1::SampleBatch& batch) const;

  calib::internal::BatchSummary Summarize(const calib::v1::SampleBatch& batch) const;

 private:
  absl::Status CheckMocap(const calib::v1::SampleBatch& batch) const;
  absl::Status CheckSensors(const calib::v1::SampleBatch& batch) const;

  absl::flat_hash_set<std::string> marker_ids_;
  absl::flat_hash_set<std::string> joints_;
  InputBounds bounds_;
  BatchLimits limits_;
};

// The row that stores `batch` of a session: `payload` is its serialized
// bytes (as the client sent them, DecodeUploadRequest), hashed here, and
// `checker` (the session robot's) summarises it.
storage::BatchRow ToBatchRow(const std::string& robot_id, const std::string& session_id,
                             const calib::v1::SampleBatch& batch, std::string payload,
                             const BatchChecker& checker);

// Decodes one UploadSamplesRequest from its wire bytes `wire` into
// `request`, and sets `batch_bytes` to the batch's serialized form: the very
// bytes the client sent for it when the batch field occurs once (as every
// encoder writes it), copied once out of `wire`, so a batch is stored and
// hashed without being serialized again; otherwise (absent, or repeated
// occurrences, which protobuf merges) the decoded batch serialized once.
// `size_hint` (e.g. the received message's length) caps what is reserved
// up front. INVALID_ARGUMENT if the bytes do not parse as the message.
absl::Status DecodeUploadRequest(google::protobuf::io::ZeroCopyInputStream& wire,
                                 int64_t size_hint, calib::v1::UploadSamplesRequest& request,
                                 std::string& batch_bytes);

// SHA-256 of the bytes (32 raw bytes): tells an identical re-sent batch from
// a clash. Cryptographic, so no clash can pass for a duplicate.
std::string ContentHash(const std::string& bytes);

// Session statistics from the stored summaries, markers and joints in config
// order (a marker absent from a batch counts as not visible in its frames).
calib::v1::SessionStats AggregateStats(const calib::v1::RobotConfig& config,
                                       const std::vector<std::string>& summaries);

}  // namespace calib::server

#endif  // CALIB_SERVER_SAMPLE_BATCHES_H_
