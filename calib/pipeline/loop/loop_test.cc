#include "calib/pipeline/loop/loop_test.h"

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <iterator>
#include <string>
#include <vector>

#include "absl/strings/str_format.h"
#include "calib/align/resample.h"
#include "calib/check.h"

namespace calib::pipeline {

absl::Status LoopTestOptions::Validate() const {
  if (!std::isfinite(clock_offset_s)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("LoopTestOptions.clock_offset_s = %g: must be finite", clock_offset_s));
  }
  if (max_frames < 0) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "LoopTestOptions.max_frames = %d: must be >= 0 (0 = every frame)", max_frames));
  }
  if (series_max_points < 0) {
    return absl::InvalidArgumentError(
        absl::StrFormat("LoopTestOptions.series_max_points = %d: must be >= 0 (0 = no series)",
                        series_max_points));
  }
  return absl::OkStatus();
}

absl::StatusOr<LoopFrames> ResampleLoopFrames(const HandKinematics& kin, const SessionData& loop,
                                              double clock_offset_s, int max_frames) {
  const RobotSpec& spec = kin.composed().spec;
  if (loop.kind != SessionKind::kLoopClosure) {
    return absl::InvalidArgumentError(
        absl::StrFormat("session %s: not a LOOP_CLOSURE session", loop.id));
  }
  if (loop.loop_fingertips.size() != 2) {
    return absl::InvalidArgumentError(
        absl::StrFormat("session %s: loop_fingertips has %d names, expected 2 (thumb, finger)",
                        loop.id, loop.loop_fingertips.size()));
  }
  LoopFrames out;
  out.thumb = spec.FingertipIndex(loop.loop_fingertips[0]);
  out.finger = spec.FingertipIndex(loop.loop_fingertips[1]);
  for (int i = 0; i < 2; ++i) {
    if ((i == 0 ? out.thumb : out.finger) < 0) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "session %s: loop_fingertips[%d] = \"%s\": the robot config has no such fingertip",
          loop.id, i, loop.loop_fingertips[i]));
    }
  }
  if (out.thumb == out.finger) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "session %s: loop_fingertips names \"%s\" twice", loop.id, loop.loop_fingertips[0]));
  }
  if (absl::Status s = loop.Validate(); !s.ok()) return s;

  // The joints moving either tip; each must have a stream in the session.
  const std::vector<int>& a = kin.fingertip_joints(out.thumb);
  const std::vector<int>& b = kin.fingertip_joints(out.finger);
  std::set_union(a.begin(), a.end(), b.begin(), b.end(), std::back_inserter(out.joints));
  std::vector<int> column;  // session column of each out.joints entry
  for (int k : out.joints) {
    const std::string& name = kin.joint_name(k);
    const auto it = std::find(loop.joints.begin(), loop.joints.end(), name);
    if (it == loop.joints.end()) {
      return absl::FailedPreconditionError(absl::StrFormat(
          "session %s: joint %s moves fingertip \"%s\" but the session has no sensor stream for it",
          loop.id, name,
          std::binary_search(a.begin(), a.end(), k) ? loop.loop_fingertips[0]
                                                    : loop.loop_fingertips[1]));
    }
    column.push_back(static_cast<int>(it - loop.joints.begin()));
  }
  if (loop.num_samples() == 0) {
    return absl::FailedPreconditionError(
        absl::StrFormat("session %s: the sensor stream is empty", loop.id));
  }

  // Only the needed columns are resampled: the others may be anything.
  const size_t n = out.joints.size();
  const size_t samples = static_cast<size_t>(loop.num_samples());
  std::vector<double> values(samples * n);
  for (size_t s = 0; s < samples; ++s) {
    for (size_t c = 0; c < n; ++c) {
      values[s * n + c] = loop.raw[s * loop.joints.size() + static_cast<size_t>(column[c])];
    }
  }
  absl::StatusOr<align::ResampledStream> r =
      align::ResampleStream(loop.sensor_timestamps_s, values, static_cast<int>(n),
                            loop.mocap_timestamps_s, clock_offset_s);
  if (!r.ok()) {
    return absl::Status(r.status().code(),
                        absl::StrFormat("session %s: %s", loop.id, r.status().message()));
  }
  if (r->num_in_span == 0) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "session %s: none of its %d mocap frames lies within the sensor stream's span "
        "[%.3f, %.3f] s (clock offset %.4f s)",
        loop.id, loop.num_frames(), loop.sensor_timestamps_s.front(),
        loop.sensor_timestamps_s.back(), clock_offset_s));
  }
  std::vector<int64_t> in_span;
  in_span.reserve(static_cast<size_t>(r->num_in_span));
  for (size_t f = 0; f < r->in_span.size(); ++f) {
    if (r->in_span[f]) in_span.push_back(static_cast<int64_t>(f));
  }
  const int64_t total = static_cast<int64_t>(in_span.size());
  const int64_t keep = max_frames > 0 ? std::min<int64_t>(max_frames, total) : total;
  out.frames.reserve(static_cast<size_t>(keep));
  out.raw.reserve(static_cast<size_t>(keep) * n);
  for (int64_t i = 0; i < keep; ++i) {
    // Evenly strided: floor(i * total / keep) is strictly increasing for keep <= total.
    const int64_t f = in_span[static_cast<size_t>(i * total / keep)];
    out.frames.push_back(f);
    for (size_t c = 0; c < n; ++c) out.raw.push_back(r->Value(static_cast<size_t>(f), c));
  }
  return out;
}

absl::StatusOr<LoopTipPoser> LoopTipPoser::Create(const HandKinematics& kin,
                                                   const LoopFrames& frames) {
  absl::StatusOr<MjDataPtr> data = kin.composed().model.MakeData();
  if (!data.ok()) return data.status();
  return LoopTipPoser(kin, frames, *std::move(data));
}

LoopTipPoser::LoopTipPoser(const HandKinematics& kin, const LoopFrames& frames, MjDataPtr data)
    : kin_(&kin), frames_(&frames), data_(std::move(data)) {
  const ComposedModel& composed = kin.composed();
  const mjModel& m = composed.model.mj();
  q_.resize(composed.num_sensors());
  for (int k = 0; k < composed.num_sensors(); ++k) {
    q_[k] = m.qpos0[composed.sensor_qpos_addresses[k]];
  }
  contact_m_ = composed.spec.fingertips[frames.thumb].radius_m +
               composed.spec.fingertips[frames.finger].radius_m;
  thumb_site_ = composed.fingertip_site_ids[frames.thumb];
  finger_site_ = composed.fingertip_site_ids[frames.finger];
}

void LoopTipPoser::Pose(size_t f, const std::vector<JointCalibration>& calibration) {
  for (size_t c = 0; c < frames_->joints.size(); ++c) {
    const int k = frames_->joints[c];
    q_[k] = calibration[k].AngleRadFromRaw(frames_->Raw(f, c));
  }
  kin_->composed().SetPose(q_, data_.get());
}

Eigen::Map<const Eigen::Vector3d> LoopTipPoser::thumb() const {
  return Eigen::Map<const Eigen::Vector3d>(data_->site_xpos + 3 * thumb_site_);
}

Eigen::Map<const Eigen::Vector3d> LoopTipPoser::finger() const {
  return Eigen::Map<const Eigen::Vector3d>(data_->site_xpos + 3 * finger_site_);
}

absl::StatusOr<LoopTestStats> RunLoopTest(const HandKinematics& kin, const SessionData& loop,
                                          const std::vector<JointCalibration>& calibration,
                                          const LoopTestOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  const ComposedModel& composed = kin.composed();
  if (calibration.size() != static_cast<size_t>(composed.num_sensors())) {
    return absl::InvalidArgumentError(
        absl::StrFormat("calibration has %d joints, the robot config %d sensors",
                        calibration.size(), composed.num_sensors()));
  }
  absl::StatusOr<LoopFrames> frames =
      ResampleLoopFrames(kin, loop, options.clock_offset_s, options.max_frames);
  if (!frames.ok()) return frames.status();

  absl::StatusOr<LoopTipPoser> tips = LoopTipPoser::Create(kin, *frames);
  if (!tips.ok()) return tips.status();
  std::vector<double> errors(frames->frames.size());
  for (size_t f = 0; f < frames->frames.size(); ++f) {
    tips->Pose(f, calibration);
    errors[f] = std::abs((tips->thumb() - tips->finger()).norm() - tips->contact_m());
  }
  CALIB_CHECK(!errors.empty()) << "ResampleLoopFrames returned no frames";

  LoopTestStats stats;
  stats.thumb = loop.loop_fingertips[0];
  stats.finger = loop.loop_fingertips[1];
  stats.frames = static_cast<int64_t>(errors.size());
  const size_t total = errors.size();
  const size_t points = std::min(total, static_cast<size_t>(options.series_max_points));
  stats.series_time_s.reserve(points);
  stats.series_error_m.reserve(points);
  for (size_t i = 0; i < points; ++i) {
    // Evenly strided as in ResampleLoopFrames: increasing for points <= total.
    const size_t f = i * total / points;
    stats.series_time_s.push_back(loop.mocap_timestamps_s[static_cast<size_t>(frames->frames[f])]);
    stats.series_error_m.push_back(errors[f]);
  }
  double sum = 0;
  for (double e : errors) sum += e;
  stats.mean_m = sum / static_cast<double>(errors.size());
  std::sort(errors.begin(), errors.end());
  const size_t n = errors.size();
  stats.median_m = n % 2 == 1 ? errors[n / 2] : 0.5 * (errors[n / 2 - 1] + errors[n / 2]);
  // Nearest rank: the smallest value with at least 95% of the frames at or below it.
  const size_t rank = static_cast<size_t>(std::ceil(0.95 * static_cast<double>(n)));
  stats.p95_m = errors[std::max<size_t>(rank, 1) - 1];
  stats.max_m = errors.back();
  return stats;
}

}  // namespace calib::pipeline
