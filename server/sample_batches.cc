#include "server/sample_batches.h"

#include <openssl/sha.h>

#include <cmath>

#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/wire_format_lite.h>

#include "absl/container/flat_hash_map.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "server/resource_names.h"

namespace calib::server {
namespace {

using calib::v1::SampleBatch;

constexpr const char* kAxis[3] = {"x", "y", "z"};

absl::Status Invalid(const SampleBatch& batch, const std::string& what) {
  return absl::InvalidArgumentError(absl::StrFormat("batch seq=%d: %s", batch.seq(), what));
}

// Timestamps must be finite, within the clock bounds and non-decreasing
// within the batch.
absl::Status CheckTimestamps(const SampleBatch& batch, const char* block,
                             const google::protobuf::RepeatedField<double>& t,
                             const InputBounds& bounds) {
  for (int i = 0; i < t.size(); ++i) {
    if (!std::isfinite(t[i])) {
      return Invalid(batch, absl::StrFormat("%s.timestamps_s[%d] is %f; must be finite", block, i,
                                            t[i]));
    }
    if (t[i] < bounds.min_timestamp_s || t[i] > bounds.max_timestamp_s) {
      return Invalid(batch, absl::StrFormat("%s.timestamps_s[%d] is %.6f s; outside the clock "
                                            "bounds %g..%g s (config.timestamp_bounds)",
                                            block, i, t[i], bounds.min_timestamp_s,
                                            bounds.max_timestamp_s));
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
      return Invalid(batch, absl::StrFormat("%s[%d] = %s: unknown %s (not in the robot config)",
                                            field, i, QuoteForError(columns[i]), what));
    }
    if (!seen.insert(columns[i]).second) {
      return Invalid(batch, absl::StrFormat("%s[%d] = %s is listed twice", field, i,
                                            QuoteForError(columns[i])));
    }
  }
  return absl::OkStatus();
}

}  // namespace

InputBounds InputBounds::FromConfig(const calib::v1::RobotConfig& config) {
  InputBounds bounds;
  for (const auto& sensor : config.sensors()) {
    RawRange range;
    if (sensor.has_raw_range()) range = {sensor.raw_range().min(), sensor.raw_range().max()};
    bounds.raw[sensor.joint()] = range;
  }
  const calib::v1::MocapWorkspace& workspace = config.mocap_workspace();
  if (workspace.center_m_size() == 3) {
    for (int a = 0; a < 3; ++a) bounds.workspace_center_m[a] = workspace.center_m(a);
  }
  if (workspace.radius_m() > 0) bounds.workspace_radius_m = workspace.radius_m();
  if (config.has_timestamp_bounds()) {
    bounds.min_timestamp_s = config.timestamp_bounds().min_s();
    bounds.max_timestamp_s = config.timestamp_bounds().max_s();
  }
  return bounds;
}

BatchChecker::BatchChecker(const calib::v1::RobotConfig& config, BatchLimits limits)
    : bounds_(InputBounds::FromConfig(config)), limits_(limits) {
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
  if (absl::Status s = CheckTimestamps(batch, "mocap", mocap.timestamps_s(), bounds_); !s.ok()) {
    return s;
  }
  // Positions of visible markers must be finite and inside the workspace;
  // invisible ones are ignored.
  const double* center = bounds_.workspace_center_m;
  for (int64_t f = 0; f < frames; ++f) {
    for (int64_t m = 0; m < markers; ++m) {
      if (!mocap.visible(f * markers + m)) continue;
      const int64_t first = (f * markers + m) * 3;
      double squared_m2 = 0;
      for (int a = 0; a < 3; ++a) {
        const int64_t i = first + a;
        if (!std::isfinite(mocap.positions_m(i))) {
          return Invalid(batch, absl::StrFormat("mocap.positions_m[%d] (frame %d, marker %s, "
                                                "%s) is %f; visible markers need finite positions",
                                                i, f, QuoteForError(mocap.marker_ids(m)), kAxis[a],
                                                mocap.positions_m(i)));
        }
        const double d = double{mocap.positions_m(i)} - center[a];
        squared_m2 += d * d;
      }
      const double distance_m = std::sqrt(squared_m2);
      if (distance_m > bounds_.workspace_radius_m) {
        return Invalid(batch,
                       absl::StrFormat("mocap.positions_m[%d..%d] (frame %d, marker %s) is "
                                       "(%g, %g, %g) m, %g m from the workspace centre (%g, %g, "
                                       "%g); outside the workspace radius %g m "
                                       "(config.mocap_workspace)",
                                       first, first + 2, f, QuoteForError(mocap.marker_ids(m)),
                                       mocap.positions_m(first), mocap.positions_m(first + 1),
                                       mocap.positions_m(first + 2), distance_m, center[0],
                                       center[1], center[2], bounds_.workspace_radius_m));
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
  if (absl::Status s = CheckTimestamps(batch, "sensors", sensors.timestamps_s(), bounds_);
      !s.ok()) {
    return s;
  }
  // Columns are known joints (checked above), so each has a range.
  std::vector<InputBounds::RawRange> ranges;
  ranges.reserve(joints);
  for (const std::string& joint : sensors.joints()) ranges.push_back(bounds_.raw.at(joint));
  for (int64_t i = 0; i < sensors.raw_size(); ++i) {
    const double raw = sensors.raw(i);
    const InputBounds::RawRange& range = ranges[i % joints];
    if (!std::isfinite(raw)) {
      return Invalid(batch, absl::StrFormat("sensors.raw[%d] (sample %d, joint %s) is %f; "
                                            "must be finite",
                                            i, i / joints, QuoteForError(sensors.joints(i % joints)),
                                            raw));
    }
    if (raw < range.min || raw > range.max) {
      return Invalid(batch, absl::StrFormat("sensors.raw[%d] (sample %d, joint %s) is %g; "
                                            "outside the sensor's raw range %g..%g "
                                            "(config.sensors[].raw_range)",
                                            i, i / joints, QuoteForError(sensors.joints(i % joints)),
                                            raw, range.min, range.max));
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

absl::Status DecodeUploadRequest(google::protobuf::io::ZeroCopyInputStream& wire,
                                 int64_t size_hint, calib::v1::UploadSamplesRequest& request,
                                 std::string& batch_bytes) {
  using google::protobuf::internal::WireFormatLite;
  using Request = calib::v1::UploadSamplesRequest;
  constexpr uint32_t kSessionTag =
      WireFormatLite::MakeTag(Request::kSessionFieldNumber, WireFormatLite::WIRETYPE_LENGTH_DELIMITED);
  constexpr uint32_t kBatchTag =
      WireFormatLite::MakeTag(Request::kBatchFieldNumber, WireFormatLite::WIRETYPE_LENGTH_DELIMITED);
  const auto malformed = [](absl::string_view what) {
    return absl::InvalidArgumentError(
        absl::StrCat("the UploadSamplesRequest does not parse: ", what));
  };
  // Clear() keeps the batch's arrays allocated for the next message.
  request.Clear();
  batch_bytes.clear();
  google::protobuf::io::CodedInputStream in(&wire);
  in.SetTotalBytesLimit(INT32_MAX);
  int batches = 0;
  std::string occurrence;
  while (const uint32_t tag = in.ReadTag()) {
    if (tag == kSessionTag) {
      if (!WireFormatLite::ReadString(&in, request.mutable_session()) ||
          !WireFormatLite::VerifyUtf8String(request.session().data(),
                                            static_cast<int>(request.session().size()),
                                            WireFormatLite::PARSE, "session")) {
        return malformed("session is not a UTF-8 string");
      }
    } else if (tag == kBatchTag) {
      uint32_t length = 0;
      if (!in.ReadVarint32(&length)) return malformed("batch length");
      // Appended a buffer at a time: no zero-filling of the string first.
      std::string& out = batches == 0 ? batch_bytes : occurrence;
      out.clear();
      out.reserve(std::min<int64_t>(length, std::max<int64_t>(size_hint, 0)));
      for (uint32_t left = length; left > 0;) {
        const void* data;
        int size;
        if (!in.GetDirectBufferPointer(&data, &size)) return malformed("batch is truncated");
        const int take = static_cast<int>(std::min<uint32_t>(left, static_cast<uint32_t>(size)));
        out.append(static_cast<const char*>(data), take);
        in.Skip(take);
        left -= take;
      }
      // A repeated embedded message merges into the first, as protobuf does.
      const bool parsed = batches == 0 ? request.mutable_batch()->ParseFromString(out)
                                       : request.mutable_batch()->MergeFromString(out);
      if (!parsed) return malformed("batch is not a SampleBatch");
      ++batches;
    } else if (!WireFormatLite::SkipField(&in, tag)) {
      return malformed(absl::StrCat("field with tag ", tag));
    }
  }
  if (!in.ConsumedEntireMessage()) return malformed("stray end-group tag");
  if (batches != 1) batch_bytes = request.batch().SerializeAsString();
  return absl::OkStatus();
}

std::string ContentHash(const std::string& bytes) {
  std::string digest(SHA256_DIGEST_LENGTH, '\0');
  SHA256(reinterpret_cast<const unsigned char*>(bytes.data()), bytes.size(),
         reinterpret_cast<unsigned char*>(digest.data()));
  return digest;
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

storage::BatchRow ToBatchRow(const std::string& robot_id, const std::string& session_id,
                             const calib::v1::SampleBatch& batch, std::string payload,
                             const BatchChecker& checker) {
  storage::BatchRow row;
  row.robot_id = robot_id;
  row.session_id = session_id;
  row.seq = batch.seq();
  row.payload = std::move(payload);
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
  return row;
}

}  // namespace calib::server
