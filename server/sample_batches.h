// Checking an uploaded SampleBatch against its robot's config, and the
// per-batch summaries that session statistics are aggregated from.
//
// Only what can be judged from the batch alone is checked here (value counts,
// NaN/inf, known marker ids and joints, timestamps within the batch, size).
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

#include "absl/container/flat_hash_set.h"
#include "absl/status/status.h"
#include "calib/internal/batch_summary.pb.h"
#include "calib/v1/robot.pb.h"
#include "calib/v1/session.pb.h"

namespace calib::server {

struct BatchLimits {
  // A batch's serialized size may not exceed this (RESOURCE_EXHAUSTED).
  int64_t max_batch_bytes = 16 << 20;
};

class BatchChecker {
 public:
  BatchChecker(const calib::v1::RobotConfig& config, BatchLimits limits);

  // OK, RESOURCE_EXHAUSTED (too big, with the limit) or INVALID_ARGUMENT
  // naming the batch seq, the index and the field.
  absl::Status Check(const calib::v1::SampleBatch& batch) const;

  calib::internal::BatchSummary Summarize(const calib::v1::SampleBatch& batch) const;

 private:
  absl::Status CheckMocap(const calib::v1::SampleBatch& batch) const;
  absl::Status CheckSensors(const calib::v1::SampleBatch& batch) const;

  absl::flat_hash_set<std::string> marker_ids_;
  absl::flat_hash_set<std::string> joints_;
  BatchLimits limits_;
};

// A stable 64-bit hash of the bytes (word-wise FNV-1a): tells an identical
// re-sent batch from a clash.
uint64_t ContentHash(const std::string& bytes);

// Session statistics from the stored summaries, markers and joints in config
// order (a marker absent from a batch counts as not visible in its frames).
calib::v1::SessionStats AggregateStats(const calib::v1::RobotConfig& config,
                                       const std::vector<std::string>& summaries);

}  // namespace calib::server

#endif  // CALIB_SERVER_SAMPLE_BATCHES_H_
