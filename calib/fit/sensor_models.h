// Sensor models of the paper (III-E): the map from a joint sensor's raw count
// to the joint angle in radians.
//
//  - AffineModel (potentiometers): angle_rad = a * raw + b.
//  - RationalHallModel (Hall sensors): with x = (raw - mu) / sigma,
//      angle_rad = (p1 x^3 + p2 x^2 + p3 x + p4) / (x^2 + q1 x + q2).
//    mu and sigma are NOT free parameters: an affine change of x is absorbed
//    exactly by p and q (docs/design.md, "The Hall model's redundant parameters"), so they are
//    fixed to the mean and standard deviation of the raw values the model was
//    fitted on, and only p, q are fitted. Compare models by their curves
//    (Curve / AngleRadFromRaw), never by raw coefficients.
//
// Contract (RationalHallModel): the rational form is only trusted over the
// raw range it was fitted on, [raw_min, raw_max]. Inside it,
// DenominatorPositive() reports (analytically) whether x^2 + q1 x + q2 > 0;
// FitSensor only returns models for which it is. Outside it, AngleRadFromRaw
// extrapolates LINEARLY from the nearer end point with the curve's slope
// there, so a cubic-over-quadratic's tail (or a pole beyond the range) never
// reaches the caller; `Covers(raw)` tells whether a value was extrapolated.
//
// Example:
//   RationalHallModel m;  // from FitSensor
//   if (!m.Covers(raw)) ...;  // extrapolated linearly
//   double angle_rad = m.AngleRadFromRaw(raw);
#ifndef CALIB_CALIB_FIT_SENSOR_MODELS_H_
#define CALIB_CALIB_FIT_SENSOR_MODELS_H_

#include <array>

namespace calib::fit {

struct AffineModel {
  double a = 0;  // rad per count
  double b = 0;  // rad
  double AngleRadFromRaw(double raw) const { return a * raw + b; }
};

struct RationalHallModel {
  double mu = 0;                           // raw counts, fixed (mean of the fitted raws)
  double sigma = 1;                        // raw counts, fixed (std of the fitted raws), > 0
  std::array<double, 4> p = {0, 0, 0, 0};  // numerator, highest power first
  std::array<double, 2> q = {0, 1};        // denominator x^2 + q[0] x + q[1]
  double raw_min = 0;                      // the covered (fitted) raw range
  double raw_max = 0;

  double X(double raw) const { return (raw - mu) / sigma; }
  bool Covers(double raw) const { return raw >= raw_min && raw <= raw_max; }
  // The rational form itself, at any raw (no extrapolation rule).
  double RationalAngleRad(double raw) const;
  // d RationalAngleRad / d raw, rad per count.
  double RationalSlope(double raw) const;
  // Rational inside [raw_min, raw_max], linear from the end points outside.
  double AngleRadFromRaw(double raw) const;
  // min of x^2 + q1 x + q2 over x in [X(raw_lo), X(raw_hi)] (analytic: the
  // vertex -q1/2 clamped to the interval).
  double MinDenominator(double raw_lo, double raw_hi) const;
  bool DenominatorPositive(double raw_lo, double raw_hi) const {
    return MinDenominator(raw_lo, raw_hi) > 0;
  }
  bool DenominatorPositive() const { return DenominatorPositive(raw_min, raw_max); }
};

}  // namespace calib::fit

#endif  // CALIB_CALIB_FIT_SENSOR_MODELS_H_
