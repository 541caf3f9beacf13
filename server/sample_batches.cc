#include "server/sample_batches.h"

#include <cmath>
#include <cstring>

#include "absl/container/flat_hash_map.h"
#include "absl/strings/str_format.h"

namespace calib::server {
namespace {

using calib::v1::SampleBatch;

constexpr const char* kAxis[3] = {"x", "y", "z"};

absl::Status Invalid(const SampleBatch& batch, const std::string& what) {
  return absl::InvalidArgumentError(absl::StrFormat("batch seq=%d: %s", batch.seq(), what));
}

// Timestamps must be finite and non-decreasing within the batch.
absl::Status CheckTimestamps(const SampleBatch& batch, const char* block,
                             const google::protobuf::RepeatedField<double>& t) {
  for (int i = 0; i < t.size(); ++i) {
    if (!std::isfinite(t[i])) {
      return Invalid(batch, absl::StrFormat("%s.timestamps_s[%d] is %f; must be finite", block, i,
                                            t[i]));
    }
    if (i > 0 && t[i] < t[i - 1]) {
      return Invalid(batch, absl::StrFormat("%s.timestamps_s[%d] = %.6f goes backwards "
                                            "(timestamps_s[%d] = %.6f)",
                                            block, i, t[i], i - 1, t[i - 1]));
    }
  }
  return absl::OkStatus();
}

// Column names must be known to the robot config and listed once.
absl::Status CheckColumns(const SampleBatch& batch, const char* field,
                          const google::protobuf::RepeatedPtrField<std::string>& columns,
                          const absl::flat_hash_set<std::string>& known, const char* what) {
  absl::flat_hash_set<std::string_view> seen;
  for (int i = 0; i < columns.size(); ++i) {
    if (!known.contains(columns[i])) {
      return Invalid(batch, absl::StrFormat("%s[%d] = \"%s\": unknown %s (not in the robot config)",
                                            field, i, columns[i], what));
    }
    if (!seen.insert(columns[i]).second) {
      return Invalid(batch, absl::StrFormat("%s[%d] = \"%s\" is listed twice", field, i,
                                            columns[i]));
    }
  }
  return absl::OkStatus();
}

}  // namespace

BatchChecker::BatchChecker(const calib::v1::RobotConfig& config, BatchLimits limits)
    : limits_(limits) {
  for (const auto& marker : config.markers()) marker_ids_.insert(marker.id());
  for (const auto& sensor : config.sensors()) joints_.insert(sensor.joint());
}

absl::Status BatchChecker::Check(const SampleBatch& batch) const {
  const int64_t bytes = static_cast<int64_t>(batch.ByteSizeLong());
  if (bytes > limits_.max_batch_bytes) {
    return absl::ResourceExhaustedError(absl::StrFormat(
        "batch seq=%d is %d bytes; the limit is %d bytes per batch (calibd --max-batch-bytes): "
        "send smaller batches",
        batch.seq(), bytes, limits_.max_batch_bytes));
  }
  if (batch.seq() < 0) return Invalid(batch, "seq is negative; batches are numbered from 0");
  if (batch.mocap().timestamps_s_size() == 0 && batch.sensors().timestamps_s_size() == 0) {
    return Invalid(batch, "holds no mocap frame and no sensor sample");
  }
  if (absl::Status s = CheckMocap(batch); !s.ok()) return s;
  return CheckSensors(batch);
}

absl::Status BatchChecker::CheckMocap(const SampleBatch& batch) const {
  const calib::v1::MocapBlock& mocap = batch.mocap();
  const int64_t frames = mocap.timestamps_s_size();
  const int64_t markers = mocap.marker_ids_size();
  if (absl::Status s = CheckColumns(batch, "mocap.marker_ids", mocap.marker_ids(), marker_ids_,
                                    "marker id");
      !s.ok()) {
    return s;
  }
  if (frames > 0 && markers == 0) return Invalid(batch, "mocap has frames but no marker_ids");
  if (mocap.positions_m_size() != frames * markers * 3) {
    return Invalid(batch, absl::StrFormat("mocap.positions_m has %d values; expected %d "
                                          "(%d frames x %d markers x 3)",
                                          mocap.positions_m_size(), frames * markers * 3, frames,
                                          markers));
  }
  if (mocap.visible_size() != frames * markers) {
    return Invalid(batch, absl::StrFormat("mocap.visible has %d values; expected %d "
                                          "(%d frames x %d markers)",
                                          mocap.visible_size(), frames * markers, frames, markers));
  }
  if (absl::Status s = CheckTimestamps(batch, "mocap", mocap.timestamps_s()); !s.ok()) return s;
  // Positions of visible markers must be finite; invisible ones are ignored.
  for (int64_t f = 0; f < frames; ++f) {
    for (int64_t m = 0; m < markers; ++m) {
      if (!mocap.visible(f * markers + m)) continue;
      for (int a = 0; a < 3; ++a) {
        const int64_t i = (f * markers + m) * 3 + a;
        if (!std::isfinite(mocap.positions_m(i))) {
          return Invalid(batch, absl::StrFormat("mocap.positions_m[%d] (frame %d, marker \"%s\", "
                                                "%s) is %f; visible markers need finite positions",
                                                i, f, mocap.marker_ids(m), kAxis[a],
                                                mocap.positions_m(i)));
        }
      }
    }
  }
  return absl::OkStatus();
}

absl::Status BatchChecker::CheckSensors(const SampleBatch& batch) const {
  const calib::v1::SensorBlock& sensors = batch.sensors();
  const int64_t samples = sensors.timestamps_s_size();
  const int64_t joints = sensors.joints_size();
  if (absl::Status s = CheckColumns(batch, "sensors.joints", sensors.joints(), joints_, "joint");
      !s.ok()) {
    return s;
  }
  if (samples > 0 && joints == 0) return Invalid(batch, "sensors has samples but no joints");
  if (sensors.raw_size() != samples * joints) {
    return Invalid(batch, absl::StrFormat("sensors.raw has %d values; expected %d "
                                          "(%d samples x %d joints)",
                                          sensors.raw_size(), samples * joints, samples, joints));
  }
  if (absl::Status s = CheckTimestamps(batch, "sensors", sensors.timestamps_s()); !s.ok()) {
    return s;
  }
  for (int64_t i = 0; i < sensors.raw_size(); ++i) {
    if (!std::isfinite(sensors.raw(i))) {
      return Invalid(batch, absl::StrFormat("sensors.raw[%d] (sample %d, joint \"%s\") is %f; "
                                            "must be finite",
                                            i, i / joints, sensors.joints(i % joints),
                                            sensors.raw(i)));
    }
  }
  return absl::OkStatus();
}

calib::internal::BatchSummary BatchChecker::Summarize(const SampleBatch& batch) const {
  calib::internal::BatchSummary summary;
  const calib::v1::MocapBlock& mocap = batch.mocap();
  const calib::v1::SensorBlock& sensors = batch.sensors();
  const int frames = mocap.timestamps_s_size();
  const int markers = mocap.marker_ids_size();
  summary.set_mocap_frames(frames);
  if (frames > 0) {
    summary.set_mocap_first_s(mocap.timestamps_s(0));
    summary.set_mocap_last_s(mocap.timestamps_s(frames - 1));
  }
  for (int m = 0; m < markers; ++m) {
    int64_t visible = 0;
    for (int f = 0; f < frames; ++f) visible += mocap.visible(f * markers + m) ? 1 : 0;
    auto* count = summary.add_markers();
    count->set_marker_id(mocap.marker_ids(m));
    count->set_visible_frames(visible);
  }
  const int samples = sensors.timestamps_s_size();
  const int joints = sensors.joints_size();
  summary.set_sensor_samples(samples);
  if (samples > 0) {
    summary.set_sensor_first_s(sensors.timestamps_s(0));
    summary.set_sensor_last_s(sensors.timestamps_s(samples - 1));
  }
  for (int j = 0; j < joints; ++j) {
    double lo = INFINITY, hi = -INFINITY;
    for (int s = 0; s < samples; ++s) {
      const double raw = sensors.raw(s * joints + j);
      lo = std::min(lo, raw);
      hi = std::max(hi, raw);
    }
    auto* range = summary.add_joints();
    range->set_joint(sensors.joints(j));
    range->set_samples(samples);
    range->set_min_raw(samples > 0 ? lo : 0);
    range->set_max_raw(samples > 0 ? hi : 0);
  }
  summary.set_payload_bytes(static_cast<int64_t>(batch.ByteSizeLong()));
  return summary;
}

uint64_t ContentHash(const std::string& bytes) {
  // FNV-1a over 8-byte words (then the tail bytes): the same mixing as FNV-1a,
  // eight times fewer multiplies, which matters at hundreds of MB per session.
  // Stable across processes and builds, since it is stored.
  constexpr uint64_t kPrime = 1099511628211ULL;
  uint64_t hash = 1469598103934665603ULL;
  size_t i = 0;
  for (; i + 8 <= bytes.size(); i += 8) {
    uint64_t word;
    std::memcpy(&word, bytes.data() + i, 8);
    hash = (hash ^ word) * kPrime;
    hash ^= hash >> 29;
  }
  for (; i < bytes.size(); ++i) hash = (hash ^ static_cast<unsigned char>(bytes[i])) * kPrime;
  return hash ^ bytes.size();
}

calib::v1::SessionStats AggregateStats(const calib::v1::RobotConfig& config,
                                       const std::vector<std::string>& summaries) {
  calib::v1::SessionStats stats;
  absl::flat_hash_map<std::string, int64_t> visible;
  struct Range {
    int64_t samples = 0;
    double lo = INFINITY, hi = -INFINITY;
  };
  absl::flat_hash_map<std::string, Range> ranges;
  int64_t mocap_frames = 0, sensor_samples = 0, bytes = 0;
  double mocap_first = 0, mocap_last = 0, sensor_first = 0, sensor_last = 0;

  // Batches are in seq order and timestamps never go backwards, so the first
  // and last non-empty batches bound each stream.
  for (const std::string& raw : summaries) {
    calib::internal::BatchSummary summary;
    if (!summary.ParseFromString(raw)) continue;
    if (summary.mocap_frames() > 0) {
      if (mocap_frames == 0) mocap_first = summary.mocap_first_s();
      mocap_last = summary.mocap_last_s();
      mocap_frames += summary.mocap_frames();
    }
    if (summary.sensor_samples() > 0) {
      if (sensor_samples == 0) sensor_first = summary.sensor_first_s();
      sensor_last = summary.sensor_last_s();
      sensor_samples += summary.sensor_samples();
    }
    for (const auto& m : summary.markers()) visible[m.marker_id()] += m.visible_frames();
    for (const auto& j : summary.joints()) {
      Range& r = ranges[j.joint()];
      if (j.samples() == 0) continue;
      r.samples += j.samples();
      r.lo = std::min(r.lo, j.min_raw());
      r.hi = std::max(r.hi, j.max_raw());
    }
    bytes += summary.payload_bytes();
  }

  auto fill = [](calib::v1::StreamStats* s, int64_t count, double first, double last) {
    s->set_count(count);
    s->set_first_timestamp_s(first);
    s->set_last_timestamp_s(last);
    s->set_span_s(last - first);
    s->set_effective_rate_hz(count >= 2 && last > first ? (count - 1) / (last - first) : 0);
  };
  stats.set_batches(static_cast<int64_t>(summaries.size()));
  fill(stats.mutable_mocap(), mocap_frames, mocap_first, mocap_last);
  fill(stats.mutable_sensors(), sensor_samples, sensor_first, sensor_last);
  stats.set_stored_bytes(bytes);
  for (const auto& marker : config.markers()) {
    auto* v = stats.add_markers();
    v->set_marker_id(marker.id());
    v->set_visible_frames(visible[marker.id()]);
    v->set_visible_fraction(mocap_frames > 0 ? double(v->visible_frames()) / mocap_frames : 0);
  }
  for (const auto& sensor : config.sensors()) {
    auto* j = stats.add_joints();
    const Range& r = ranges[sensor.joint()];
    j->set_joint(sensor.joint());
    j->set_samples(r.samples);
    j->set_min_raw(r.samples > 0 ? r.lo : 0);
    j->set_max_raw(r.samples > 0 ? r.hi : 0);
  }
  return stats;
}

}  // namespace calib::server
