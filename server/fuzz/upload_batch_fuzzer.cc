// libFuzzer target for the upload path's decoder and checker: the bytes of one
// UploadSamplesRequest as it arrives on the stream, parsed, checked by
// BatchChecker against the built-in shadow_hand robot's config, and, when
// accepted, summarised and aggregated into session statistics as
// sample_service.cc does before and after the commit.
//
// Any input must: fail to parse, be refused with a status naming the batch,
// or give a summary and stats that agree with the batch (counts, visibility
// within the frames, raw ranges ordered). A crash, a sanitizer report or a
// failed CALIB_CHECK is a bug in server/sample_batches.cc.
//
//   scripts/fuzz.sh upload_batch 600      # corpus: server/fuzz/upload_batch_corpus
#include <google/protobuf/stubs/logging.h>

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>

#include "absl/strings/match.h"
#include "calib/check.h"
#include "calib/robot_spec_proto.h"
#include "calib/v1/calib_service.pb.h"
#include "server/sample_batches.h"

namespace {

using calib::v1::SampleBatch;

const calib::v1::RobotConfig& ShadowHandConfig() {
  static const calib::v1::RobotConfig* config = [] {
    const char* dir = std::getenv("CALIB_MODELS_DIR");
    const std::string path = std::string(dir != nullptr ? dir : "models") + "/shadow_hand/robot.json";
    absl::StatusOr<calib::v1::RobotConfig> parsed = calib::RobotConfigFromJsonFile(path);
    CALIB_CHECK(parsed.ok()) << parsed.status() << " (run from the source root)";
    return new calib::v1::RobotConfig(*std::move(parsed));
  }();
  return *config;
}

// Small enough that inputs under -max_len reach the RESOURCE_EXHAUSTED branch.
constexpr int64_t kMaxBatchBytes = 8 << 10;

void CheckSummary(const SampleBatch& batch, const calib::internal::BatchSummary& summary) {
  const calib::v1::MocapBlock& mocap = batch.mocap();
  const calib::v1::SensorBlock& sensors = batch.sensors();
  CALIB_CHECK(summary.mocap_frames() == mocap.timestamps_s_size());
  CALIB_CHECK(summary.sensor_samples() == sensors.timestamps_s_size());
  CALIB_CHECK(summary.markers_size() == mocap.marker_ids_size());
  CALIB_CHECK(summary.joints_size() == sensors.joints_size());
  CALIB_CHECK(summary.payload_bytes() == static_cast<int64_t>(batch.ByteSizeLong()));
  for (const auto& m : summary.markers()) {
    CALIB_CHECK(m.visible_frames() >= 0 && m.visible_frames() <= summary.mocap_frames())
        << m.marker_id() << " visible in " << m.visible_frames() << " frames";
  }
  for (const auto& j : summary.joints()) {
    CALIB_CHECK(j.samples() == summary.sensor_samples());
    CALIB_CHECK(std::isfinite(j.min_raw()) && std::isfinite(j.max_raw()));
    CALIB_CHECK(j.min_raw() <= j.max_raw()) << j.joint();
  }
}

void CheckStats(const calib::v1::RobotConfig& config,
                const calib::internal::BatchSummary& summary,
                const calib::v1::SessionStats& stats) {
  CALIB_CHECK(stats.batches() == 1);
  CALIB_CHECK(stats.mocap().count() == summary.mocap_frames());
  CALIB_CHECK(stats.sensors().count() == summary.sensor_samples());
  CALIB_CHECK(stats.markers_size() == config.markers_size());
  CALIB_CHECK(stats.joints_size() == config.sensors_size());
  for (const auto& m : stats.markers()) {
    CALIB_CHECK(m.visible_fraction() >= 0 && m.visible_fraction() <= 1) << m.marker_id();
  }
  for (const calib::v1::StreamStats* s : {&stats.mocap(), &stats.sensors()}) {
    CALIB_CHECK(s->span_s() >= 0) << s->span_s();
    CALIB_CHECK(s->effective_rate_hz() >= 0) << s->effective_rate_hz();
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  // Invalid UTF-8 in a string field is logged per parse: noise at 10k inputs/s.
  static const bool quiet = (google::protobuf::SetLogHandler(nullptr), true);
  (void)quiet;
  const calib::v1::RobotConfig& config = ShadowHandConfig();
  static const calib::server::BatchChecker* checker =
      new calib::server::BatchChecker(config, {.max_batch_bytes = kMaxBatchBytes});

  calib::v1::UploadSamplesRequest request;
  if (!request.ParseFromArray(data, static_cast<int>(size))) return 0;
  const SampleBatch& batch = request.batch();
  // The content hash the duplicate check stores: any bytes, no crash.
  (void)calib::server::ContentHash(batch.SerializeAsString());

  const absl::Status status = checker->Check(batch);
  if (!status.ok()) {
    CALIB_CHECK(status.code() == absl::StatusCode::kInvalidArgument ||
                status.code() == absl::StatusCode::kResourceExhausted ||
                status.code() == absl::StatusCode::kOutOfRange)
        << status;
    CALIB_CHECK(absl::StartsWith(status.message(), "batch seq=")) << status;
    return 0;
  }
  const calib::internal::BatchSummary summary = checker->Summarize(batch);
  CheckSummary(batch, summary);
  CheckStats(config, summary, calib::server::AggregateStats(config, {summary.SerializeAsString()}));
  return 0;
}
