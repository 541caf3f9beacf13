// FittedCurve: a fitted joint calibration as the wire carries it
// (calib.v1.JointResult with joint_status JOINT_OK: an affine or rational curve plus an
// affine correction of its angle), read back once and validated.
//
// Purpose: everything that evaluates a stored result (ValidateCalibration,
// the exports, calibctl's report) reads it the same way and refuses the same
// malformed input with the same message.
//
// Contract: FittedCurveFromProto returns INVALID_ARGUMENT starting with
// `label` when the joint kept its manual calibration (joint_status != JOINT_OK), no
// curve is set, a rational curve lacks 4 p / 2 q coefficients, a parameter is
// not finite, the correction gain is 0 (proto3's unset value; the identity is
// 1), a rational curve has sigma <= 0 or an empty raw range, or its
// denominator reaches zero over that range (a pole).
//
// Example:
//   absl::StatusOr<fit::FittedCurve> curve = fit::FittedCurveFromProto(joint, "joint FFJ3");
//   if (!curve.ok()) return curve.status();
//   double angle_deg = curve->AngleDegFromRaw(2100);
#ifndef CALIB_CALIB_FIT_CURVE_PROTO_H_
#define CALIB_CALIB_FIT_CURVE_PROTO_H_

#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "calib/fit/sensor_fit.h"
#include "calib/v1/calibration.pb.h"

namespace calib::fit {

struct FittedCurve {
  // kind, affine or rational, and the covered raw range (raw_min, raw_max).
  SensorFit fit;
  double correction_offset_rad = 0;
  double correction_gain = 1;

  // correction_offset_rad + correction_gain * fit(raw).
  double AngleRadFromRaw(double raw) const;
  double AngleDegFromRaw(double raw) const;
};

// The joint's parameters in the paper's form, named as in the paper-form
// export and in error messages (a rational curve must have 4 p and 2 q).
std::vector<std::pair<std::string, double>> PaperParams(const v1::JointResult& j);

absl::StatusOr<FittedCurve> FittedCurveFromProto(const v1::JointResult& j, absl::string_view label);

}  // namespace calib::fit

#endif  // CALIB_CALIB_FIT_CURVE_PROTO_H_
