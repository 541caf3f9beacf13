#include "calib/pipeline/loop/loop_consistency.h"

#include <Eigen/Core>
#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "calib/pipeline/loop/loop_test.h"

namespace calib::pipeline {
namespace {

constexpr double kRadPerDeg = M_PI / 180;
// Mean over the interpolation weight a in [0, 1] of (1 - a)^2 + a^2: the
// variance factor of a value resampled linearly between two noisy samples.
constexpr double kResampleVarianceFactor = 2.0 / 3.0;

// d angle / d raw of `c` at raw, rad per count (central difference of one
// count: the curves are smooth on that scale).
double SlopeRadPerCount(const JointCalibration& c, double raw) {
  return 0.5 * (c.AngleRadFromRaw(raw + 1) - c.AngleRadFromRaw(raw - 1));
}

}  // namespace

absl::Status LoopConsistencyOptions::Validate() const {
  if (!std::isfinite(clock_offset_s)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "LoopConsistencyOptions.clock_offset_s = %g: must be finite", clock_offset_s));
  }
  if (!(mismatch_ratio > 1) || !std::isfinite(mismatch_ratio)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "LoopConsistencyOptions.mismatch_ratio = %g: must be finite and > 1", mismatch_ratio));
  }
  if (!(min_excess_m >= 0) || !std::isfinite(min_excess_m)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "LoopConsistencyOptions.min_excess_m = %g: must be finite and >= 0", min_excess_m));
  }
  if (max_frames < 1) {
    return absl::InvalidArgumentError(
        absl::StrFormat("LoopConsistencyOptions.max_frames = %d: must be >= 1", max_frames));
  }
  return absl::OkStatus();
}

double BandSigmaRad(const std::vector<SigmaPoint>& band, double raw) {
  if (band.empty()) return 0;
  if (raw <= band.front().raw) return band.front().sigma_deg * kRadPerDeg;
  if (raw >= band.back().raw) return band.back().sigma_deg * kRadPerDeg;
  const auto hi = std::lower_bound(band.begin(), band.end(), raw,
                                   [](const SigmaPoint& p, double r) { return p.raw < r; });
  const auto lo = hi - 1;
  const double span = hi->raw - lo->raw;
  const double a = span > 0 ? (raw - lo->raw) / span : 0;
  return ((1 - a) * lo->sigma_deg + a * hi->sigma_deg) * kRadPerDeg;
}

double SampleNoiseCounts(const SessionData& session, int column) {
  const int64_t samples = session.num_samples();
  if (samples < 3) return 0;
  const size_t stride = session.joints.size();
  std::vector<double> second(static_cast<size_t>(samples - 2));
  for (int64_t i = 1; i + 1 < samples; ++i) {
    const double a = session.raw[static_cast<size_t>(i - 1) * stride + column];
    const double b = session.raw[static_cast<size_t>(i) * stride + column];
    const double c = session.raw[static_cast<size_t>(i + 1) * stride + column];
    second[static_cast<size_t>(i - 1)] = std::abs(a - 2 * b + c);
  }
  auto mid = second.begin() + static_cast<std::ptrdiff_t>(second.size() / 2);
  std::nth_element(second.begin(), mid, second.end());
  return *mid * 1.4826 / std::sqrt(6.0);
}

absl::StatusOr<LoopConsistency> CheckLoopConsistency(
    const HandKinematics& kin, const SessionData& loop,
    const std::vector<JointCalibration>& calibration,
    const std::vector<std::vector<SigmaPoint>>& bands, const LoopConsistencyOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  const ComposedModel& composed = kin.composed();
  const size_t sensors = static_cast<size_t>(composed.num_sensors());
  if (calibration.size() != sensors || bands.size() != sensors) {
    return absl::InvalidArgumentError(
        absl::StrFormat("loop consistency: %d calibrations and %d bands for %d sensors",
                        calibration.size(), bands.size(), sensors));
  }
  absl::StatusOr<LoopFrames> frames =
      ResampleLoopFrames(kin, loop, options.clock_offset_s, options.max_frames);
  if (!frames.ok()) return frames.status();

  // Each read joint's sample noise, from its raw stream in this session.
  std::vector<double> noise_counts;
  for (int k : frames->joints) {
    const auto it = std::find(loop.joints.begin(), loop.joints.end(), kin.joint_name(k));
    noise_counts.push_back(SampleNoiseCounts(loop, static_cast<int>(it - loop.joints.begin())));
  }

  absl::StatusOr<LoopTipPoser> tips = LoopTipPoser::Create(kin, *frames);
  if (!tips.ok()) return tips.status();
  const std::vector<int>& thumb_joints = kin.fingertip_joints(frames->thumb);
  const std::vector<int>& finger_joints = kin.fingertip_joints(frames->finger);

  double sum_d2 = 0, sum_noise = 0, sum_curve = 0;
  const size_t count = frames->frames.size();
  for (size_t f = 0; f < count; ++f) {
    tips->Pose(f, calibration);
    const Eigen::Vector3d th = tips->thumb();
    const Eigen::Vector3d fi = tips->finger();
    const Eigen::Vector3d delta = th - fi;
    const double dist = delta.norm();
    const double d = dist - tips->contact_m();
    sum_d2 += d * d;
    if (dist < 1e-12) continue;
    const Eigen::Vector3d normal = delta / dist;
    for (size_t c = 0; c < frames->joints.size(); ++c) {
      const int k = frames->joints[c];
      double g = 0;
      if (std::binary_search(thumb_joints.begin(), thumb_joints.end(), k)) {
        g += normal.dot(kin.JacobianColumn(tips->data(), k, th));
      }
      if (std::binary_search(finger_joints.begin(), finger_joints.end(), k)) {
        g -= normal.dot(kin.JacobianColumn(tips->data(), k, fi));
      }
      const double raw = frames->Raw(f, c);
      const double slope = SlopeRadPerCount(calibration[k], raw);
      sum_noise += g * g * slope * slope * noise_counts[c] * noise_counts[c] *
                   kResampleVarianceFactor;
      const double band = BandSigmaRad(bands[k], raw);
      sum_curve += g * g * band * band;
    }
  }
  LoopConsistency out;
  out.session = loop.id;
  out.thumb = loop.loop_fingertips[0];
  out.finger = loop.loop_fingertips[1];
  out.frames = static_cast<int64_t>(count);
  const double n = static_cast<double>(count);
  out.rms_m = std::sqrt(sum_d2 / n);
  out.noise_part_m = std::sqrt(sum_noise / n);
  out.curve_part_m = std::sqrt(sum_curve / n);
  out.predicted_rms_m = std::sqrt((sum_noise + sum_curve) / n);
  if (!(out.noise_part_m > 0)) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "session %s: no joint's sensor noise reaches the contact", loop.id));
  }
  out.noise_ratio = out.rms_m / out.noise_part_m;
  out.excess_m =
      std::sqrt(std::max(0.0, out.rms_m * out.rms_m - out.noise_part_m * out.noise_part_m));
  out.mismatch = out.noise_ratio > options.mismatch_ratio && out.excess_m > options.min_excess_m;
  out.within_curve_uncertainty = out.rms_m <= out.predicted_rms_m;
  return out;
}

std::optional<std::string> LoopMismatchWarning(const std::vector<LoopConsistency>& pairs) {
  std::vector<std::string> named;
  bool beyond_curves = false;
  for (const LoopConsistency& c : pairs) {
    if (!c.mismatch) continue;
    beyond_curves |= !c.within_curve_uncertainty;
    named.push_back(absl::StrFormat(
        "%s-%s %.2f mm rms, %.1fx the %.2f mm the sensors' noise explains%s", c.thumb, c.finger,
        1e3 * c.rms_m, c.noise_ratio, 1e3 * c.noise_part_m,
        c.within_curve_uncertainty ? " (within the curves' stated uncertainty)" : ""));
  }
  if (named.empty()) return std::nullopt;
  return absl::StrCat(
      "model_mismatch: the fingertips do not meet as the model predicts in the loop sessions: ",
      absl::StrJoin(named, "; "), ". ",
      beyond_curves
          ? "More than the curves' uncertainty explains: the fingertip geometry (fingertip "
            "positions and radii in the robot config, the distal links) differs from the model; "
            "the thumb base correction absorbed what it could. Measure the fingertips and "
            "check the loop test against this size"
          : "Either the fingertip geometry (fingertip positions and radii in the robot config, "
            "the distal links) differs from the model, or the curves are off within their "
            "stated uncertainty; measure the fingertips, and record loop sessions that move the "
            "thumb through more of its range");
}

}  // namespace calib::pipeline
