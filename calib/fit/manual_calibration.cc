#include "calib/fit/manual_calibration.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "absl/strings/str_format.h"

namespace calib::fit {
namespace {

constexpr double kRadPerDeg = M_PI / 180.0;

std::vector<CalibrationPoint> SortedByRaw(std::vector<CalibrationPoint> table) {
  std::stable_sort(
      table.begin(), table.end(),
      [](const CalibrationPoint& a, const CalibrationPoint& b) { return a.raw < b.raw; });
  return table;
}

// Segment index k such that the line through points k, k+1 serves x; the end
// segments serve everything beyond them. `key` picks raw or angle; `ascending`
// says whether key increases along the vector.
template <typename Key>
size_t SegmentFor(const std::vector<CalibrationPoint>& p, double x, Key key, bool ascending) {
  size_t k = 0;
  while (k + 2 < p.size() && (ascending ? x > key(p[k + 1]) : x < key(p[k + 1]))) ++k;
  return k;
}

}  // namespace

absl::Status PiecewiseLinearCalibration::Validate(const std::vector<CalibrationPoint>& table) {
  if (table.size() < 2) {
    return absl::InvalidArgumentError(
        absl::StrFormat("calibration table has %d point(s); at least 2 are needed", table.size()));
  }
  for (size_t i = 0; i < table.size(); ++i) {
    if (!std::isfinite(table[i].raw) || !std::isfinite(table[i].angle_deg)) {
      return absl::InvalidArgumentError(
          absl::StrFormat("calibration table row %d is not finite (raw %g, angle %g deg)", i,
                          table[i].raw, table[i].angle_deg));
    }
  }
  const std::vector<CalibrationPoint> p = SortedByRaw(table);
  double sign = 0;
  for (size_t k = 0; k + 1 < p.size(); ++k) {
    if (p[k].raw == p[k + 1].raw) {
      return absl::InvalidArgumentError(
          absl::StrFormat("calibration table has two rows with raw %g", p[k].raw));
    }
    const double d = p[k + 1].angle_deg - p[k].angle_deg;
    if (d == 0 || (sign != 0 && (d > 0) != (sign > 0))) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "calibration table is not strictly monotonic: raw %g -> %g deg, raw %g -> %g deg "
          "(sorted by raw)",
          p[k].raw, p[k].angle_deg, p[k + 1].raw, p[k + 1].angle_deg));
    }
    sign = d;
  }
  return absl::OkStatus();
}

absl::StatusOr<PiecewiseLinearCalibration> PiecewiseLinearCalibration::Create(
    std::vector<CalibrationPoint> table) {
  if (absl::Status s = Validate(table); !s.ok()) return s;
  return PiecewiseLinearCalibration(SortedByRaw(std::move(table)));
}

double PiecewiseLinearCalibration::AngleDegFromRaw(double raw) const {
  const size_t k = SegmentFor(
      points_, raw, [](const CalibrationPoint& c) { return c.raw; }, /*ascending=*/true);
  const CalibrationPoint& a = points_[k];
  const CalibrationPoint& b = points_[k + 1];
  return a.angle_deg + (raw - a.raw) * (b.angle_deg - a.angle_deg) / (b.raw - a.raw);
}

double PiecewiseLinearCalibration::AngleRadFromRaw(double raw) const {
  return AngleDegFromRaw(raw) * kRadPerDeg;
}

double PiecewiseLinearCalibration::RawFromAngleDeg(double angle_deg) const {
  const size_t k = SegmentFor(
      points_, angle_deg, [](const CalibrationPoint& c) { return c.angle_deg; }, increasing());
  const CalibrationPoint& a = points_[k];
  const CalibrationPoint& b = points_[k + 1];
  return a.raw + (angle_deg - a.angle_deg) * (b.raw - a.raw) / (b.angle_deg - a.angle_deg);
}

}  // namespace calib::fit
