// JointCalibration: one joint's raw -> angle curve, whichever form it takes.
//
// Purpose: the pipeline, the loop-closure step and the loop test evaluate
// "a calibration" without caring whether it is the robot's manual (jig)
// table, a fitted sensor model, or a fitted model corrected by loop closure.
// The correction is affine in the angle: angle = offset + gain * base(raw).
// Loop closure estimates it for the thumb base joints, whose markers see too
// little (paper III-C); for every other joint it stays the identity.
//
// Example:
//   JointCalibration manual = JointCalibration::Manual(*table);
//   JointCalibration fitted = JointCalibration::Fitted(*fit);
//   fitted.SetCorrection(0.01, 0.98);
//   double angle = fitted.AngleRadFromRaw(2100);
#ifndef CALIB_CALIB_PIPELINE_JOINT_CALIBRATION_H_
#define CALIB_CALIB_PIPELINE_JOINT_CALIBRATION_H_

#include <optional>
#include <vector>

#include "absl/status/statusor.h"
#include "calib/fit/manual_calibration.h"
#include "calib/fit/sensor_fit.h"
#include "calib/robot_spec.h"

namespace calib::pipeline {

class JointCalibration {
 public:
  enum class Source { kManual, kFitted };

  static JointCalibration Manual(fit::PiecewiseLinearCalibration table);
  static JointCalibration Fitted(fit::SensorFit fit);

  Source source() const { return fit_.has_value() ? Source::kFitted : Source::kManual; }
  // The manual table (source() == kManual) or the fit (kFitted); CHECKs.
  const fit::PiecewiseLinearCalibration& table() const;
  const fit::SensorFit& fit() const;

  // angle = offset_rad + gain * base(raw); identity by default.
  void SetCorrection(double offset_rad, double gain);
  double correction_offset_rad() const { return correction_offset_rad_; }
  double correction_gain() const { return correction_gain_; }

  double AngleRadFromRaw(double raw) const;
  double AngleDegFromRaw(double raw) const;
  // n >= 2 evenly spaced points of the curve over [raw_min, raw_max].
  std::vector<CalibrationPoint> Curve(double raw_min, double raw_max, int n) const;

 private:
  JointCalibration() = default;
  std::optional<fit::PiecewiseLinearCalibration> table_;
  std::optional<fit::SensorFit> fit_;
  double correction_offset_rad_ = 0;
  double correction_gain_ = 1;
};

// The robot's manual calibration as JointCalibrations, spec.sensors order.
// INVALID_ARGUMENT naming the joint when a table fails validation.
absl::StatusOr<std::vector<JointCalibration>> ManualCalibrations(const RobotSpec& spec);

}  // namespace calib::pipeline

#endif  // CALIB_CALIB_PIPELINE_JOINT_CALIBRATION_H_
