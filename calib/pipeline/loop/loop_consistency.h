// Loop-closure consistency: is a loop session's remaining contact residual
// what the sensors' noise and the curves' stated uncertainty predict?
//
// Purpose: the loop test (loop_test.h) says how far the fingertips are from
// touching; this says whether that is expected. With a right model, the
// signed contact residual d_f = ||c_thumb - c_finger|| - (r_thumb + r_finger)
// comes from two sources only: each sensor sample's noise and each curve's
// error, both through the contact's sensitivity to the joint. A residual
// well above that prediction means the geometry is off (fingertip positions,
// link lengths, axes), which no curve can fix: the model_mismatch warning
// names the pair and the size.
//
// Method, per frame f of the loop session (resampled as the loop test does):
//   g_fk = n_f^T (dc_thumb/dq_k - dc_finger/dq_k)    (m/rad, analytic FK)
//   var_f = sum_k g_fk^2 (s_k^2 (sigma_counts_k^2 * 2/3) + sigma_curve_k(raw_fk)^2)
// with s_k the curve's slope (rad/count), sigma_counts_k the stream's sample
// noise (robust: the median absolute second difference of the raw samples,
// x 1.4826 / sqrt(6), which motion at the sensor's rate barely touches),
// 2/3 the mean variance factor of resampling between two samples, and
// sigma_curve_k the curve's 1-sigma band (uncertainty.h; 0 where a joint has
// none). noise_ratio = rms_f(d_f) / sqrt(mean_f(noise part of var_f)).
//
// Why the noise alone is the yardstick: on the simulator with a right model
// the residual is noise (noise_ratio 0.70-1.06 over engine_bench seeds 7 and
// 11, 2-minute sessions, 8 pairs), and the curves' bands overstate what is
// left of their error at the contact (the loop-closure fit pins the thumb
// base on these sessions): the full prediction was 1.4-5x the residual.
// With the reference model error (0.3 mm per link and fingertip, after
// identification) noise_ratio was 1.2-8.0. A pair mismatches when
// noise_ratio > mismatch_ratio and the excess over the noise,
// sqrt(rms^2 - noise^2), exceeds min_excess_m. Curve errors are systematic
// over frames, so this compares second moments only; whether the curves'
// stated uncertainty could explain the excess is reported beside it.
//
// Example:
//   absl::StatusOr<LoopConsistency> c =
//       CheckLoopConsistency(kin, loop, calibration, bands, {.clock_offset_s = offset_s});
//   if (c.ok() && c->mismatch) ...  // the pair's contact does not fit the model
#ifndef CALIB_CALIB_PIPELINE_LOOP_LOOP_CONSISTENCY_H_
#define CALIB_CALIB_PIPELINE_LOOP_LOOP_CONSISTENCY_H_

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "calib/pipeline/hand_kinematics.h"
#include "calib/pipeline/joint_calibration.h"
#include "calib/pipeline/session_data.h"
#include "calib/pipeline/uncertainty.h"

namespace calib::pipeline {

struct LoopConsistencyOptions {
  // Sensor clock minus mocap clock, seconds (finite), as LoopTestOptions.
  double clock_offset_s = 0;
  // At most this many evenly strided frames (>= 1).
  int max_frames = 1000;
  // A pair mismatches when noise_ratio exceeds this (> 1) and the excess
  // over the noise exceeds min_excess_m (>= 0; 0.05 mm, about a tenth of a
  // good jig calibration's loop-test error, so a near-noiseless sensor does
  // not turn a negligible residual into a large ratio).
  double mismatch_ratio = 1.5;
  double min_excess_m = 5e-5;
  // OK, or INVALID_ARGUMENT naming the field, its value and the rule.
  absl::Status Validate() const;
};

struct LoopConsistency {
  std::string session, thumb, finger;
  int64_t frames = 0;
  // RMS of the signed contact residual d_f with the calibration, metres.
  double rms_m = 0;
  // The prediction's RMS, metres, and its two parts (sensor noise alone,
  // curve uncertainty alone; they add in quadrature).
  double predicted_rms_m = 0;
  double noise_part_m = 0, curve_part_m = 0;
  // rms_m / noise_part_m, the excess sqrt(rms^2 - noise^2) (0 when below),
  // and the verdict (options' thresholds).
  double noise_ratio = 0;
  double excess_m = 0;
  bool mismatch = false;
  // Whether the curves' stated uncertainty covers the residual
  // (rms_m <= predicted_rms_m): then the curves may explain the excess.
  bool within_curve_uncertainty = false;
};

// `bands[k]` is joint k's 1-sigma band (spec.sensors order; empty: no curve
// uncertainty for that joint). Errors: INVALID_ARGUMENT for invalid options,
// sizes that do not match the robot, or a session the loop test refuses;
// FAILED_PRECONDITION as ResampleLoopFrames, or when the noise part is 0
// (no joint's noise reaches the contact).
absl::StatusOr<LoopConsistency> CheckLoopConsistency(
    const HandKinematics& kin, const SessionData& loop,
    const std::vector<JointCalibration>& calibration,
    const std::vector<std::vector<SigmaPoint>>& bands, const LoopConsistencyOptions& options);

// Empty when no pair mismatches. Otherwise one "model_mismatch: ..." line
// naming each mismatching pair with its residual, the noise's share and
// whether the curves' uncertainty could explain it, and what to check.
std::optional<std::string> LoopMismatchWarning(const std::vector<LoopConsistency>& pairs);

// The 1-sigma of `band` at `raw` (linear between its points, constant
// beyond its ends); 0 for an empty band.
double BandSigmaRad(const std::vector<SigmaPoint>& band, double raw);

// Robust 1-sigma of one raw column's sample noise, counts: the median of
// |x[i-1] - 2 x[i] + x[i+1]| x 1.4826 / sqrt(6). 0 for fewer than 3 samples.
double SampleNoiseCounts(const SessionData& session, int column);

}  // namespace calib::pipeline

#endif  // CALIB_CALIB_PIPELINE_LOOP_LOOP_CONSISTENCY_H_
