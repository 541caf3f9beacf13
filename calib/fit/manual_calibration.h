// PiecewiseLinearCalibration: a Shadow-style manual calibration table (raw
// count -> angle in degrees) evaluated the way Shadow's driver does it
// (docs/formats.md §2): piecewise-linear interpolation over the points sorted by
// raw value, extrapolated along the two end segments.
//
// Purpose: the manual (jig) calibration is the sensor fit's starting point
// and the baseline its accuracy is compared against.
//
// Contract:
//  - Create validates the table (Validate): >= 2 points, all finite, distinct
//    raw values, and angle strictly monotonic in raw order. A table that fails
//    (e.g. the real-world defect 1162@0, 2612@22.5, 2164@45) is rejected with
//    InvalidArgument naming the rows, never evaluated.
//  - Because a valid table is strictly monotonic, the inverse RawFromAngleDeg
//    is defined everywhere (end segments extrapolate the same way).
//  - Units: degrees, as in the file; *Rad helpers convert.
//
// Example:
//   auto cal = PiecewiseLinearCalibration::Create(spec.sensors[i].manual_calibration);
//   if (!cal.ok()) return cal.status();
//   double angle_rad = cal->AngleRadFromRaw(2300);
#ifndef CALIB_CALIB_FIT_MANUAL_CALIBRATION_H_
#define CALIB_CALIB_FIT_MANUAL_CALIBRATION_H_

#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "calib/robot_spec.h"

namespace calib::fit {

class PiecewiseLinearCalibration {
 public:
  // OK, or InvalidArgument saying which rule which rows break.
  static absl::Status Validate(const std::vector<CalibrationPoint>& table);
  static absl::StatusOr<PiecewiseLinearCalibration> Create(std::vector<CalibrationPoint> table);

  // Interpolated over the raw-sorted points; beyond the first/last point the
  // end segment's line continues.
  double AngleDegFromRaw(double raw) const;
  double AngleRadFromRaw(double raw) const;
  // Exact inverse of AngleDegFromRaw (same extrapolation).
  double RawFromAngleDeg(double angle_deg) const;

  // The points sorted by increasing raw.
  const std::vector<CalibrationPoint>& points() const { return points_; }
  double raw_min() const { return points_.front().raw; }
  double raw_max() const { return points_.back().raw; }
  // True when the angle increases with raw.
  bool increasing() const { return points_.back().angle_deg > points_.front().angle_deg; }

 private:
  explicit PiecewiseLinearCalibration(std::vector<CalibrationPoint> sorted)
      : points_(std::move(sorted)) {}
  std::vector<CalibrationPoint> points_;
};

}  // namespace calib::fit

#endif  // CALIB_CALIB_FIT_MANUAL_CALIBRATION_H_
