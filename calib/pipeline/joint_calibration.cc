#include "calib/pipeline/joint_calibration.h"

#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"
#include "calib/check.h"

namespace calib::pipeline {

JointCalibration JointCalibration::Manual(fit::PiecewiseLinearCalibration table) {
  JointCalibration c;
  c.table_.emplace(std::move(table));
  return c;
}

JointCalibration JointCalibration::Fitted(fit::SensorFit fit) {
  JointCalibration c;
  c.fit_.emplace(std::move(fit));
  return c;
}

const fit::PiecewiseLinearCalibration& JointCalibration::table() const {
  CALIB_CHECK(table_.has_value()) << "JointCalibration::table() on a fitted calibration";
  return *table_;
}

const fit::SensorFit& JointCalibration::fit() const {
  CALIB_CHECK(fit_.has_value()) << "JointCalibration::fit() on a manual calibration";
  return *fit_;
}

void JointCalibration::SetCorrection(double offset_rad, double gain) {
  correction_offset_rad_ = offset_rad;
  correction_gain_ = gain;
}

double JointCalibration::AngleRadFromRaw(double raw) const {
  const double base = fit_.has_value() ? fit_->AngleRadFromRaw(raw) : table_->AngleRadFromRaw(raw);
  return correction_offset_rad_ + correction_gain_ * base;
}

double JointCalibration::AngleDegFromRaw(double raw) const {
  return AngleRadFromRaw(raw) * 180.0 / M_PI;
}

std::vector<CalibrationPoint> JointCalibration::Curve(double raw_min, double raw_max, int n) const {
  CALIB_CHECK(n >= 2) << "Curve needs 2 points, got " << n;
  std::vector<CalibrationPoint> out(n);
  for (int i = 0; i < n; ++i) {
    const double raw = raw_min + (raw_max - raw_min) * i / (n - 1);
    out[i] = {raw, AngleDegFromRaw(raw)};
  }
  return out;
}

absl::StatusOr<std::vector<JointCalibration>> ManualCalibrations(const RobotSpec& spec) {
  std::vector<JointCalibration> out;
  out.reserve(spec.sensors.size());
  for (const SensorSpec& s : spec.sensors) {
    absl::StatusOr<fit::PiecewiseLinearCalibration> table =
        fit::PiecewiseLinearCalibration::Create(s.manual_calibration);
    if (!table.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat("joint ", s.joint, ": manual calibration: ", table.status().message()));
    }
    out.push_back(JointCalibration::Manual(*std::move(table)));
  }
  return out;
}

}  // namespace calib::pipeline
