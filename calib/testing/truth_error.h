// Test and benchmark support: how far a calibration curve is from a
// simulated sensor's true curve, the figure every accuracy claim uses.
//
// Example:
//   double rms = testing::CurveErrorVsTruthDeg(truth.sensors[k], calibration[k]);
#ifndef CALIB_CALIB_TESTING_TRUTH_ERROR_H_
#define CALIB_CALIB_TESTING_TRUTH_ERROR_H_

#include <cmath>

#include "calib/sim/sensors.h"

namespace calib::testing {

// RMS over the joint's range (a uniform grid of `grid` angles) of
// curve(raw(theta)) - theta, degrees, where raw() is the noise-free true
// sensor. *mean_deg (if non-null) gets the mean signed error (the zero's
// share of it). `curve` is anything with AngleRadFromRaw(double).
template <typename Curve>
double CurveErrorVsTruthDeg(const sim::TrueSensor& truth, const Curve& curve,
                            double* mean_deg = nullptr, int grid = 400) {
  constexpr double kDeg = M_PI / 180;
  double ss = 0, sum = 0;
  for (int i = 0; i < grid; ++i) {
    const double a = truth.range().lower_rad +
                     (truth.range().upper_rad - truth.range().lower_rad) * i / (grid - 1);
    const double e = (curve.AngleRadFromRaw(truth.RawFromAngle(a)) - a) / kDeg;
    ss += e * e;
    sum += e;
  }
  if (mean_deg != nullptr) *mean_deg = sum / grid;
  return std::sqrt(ss / grid);
}

}  // namespace calib::testing

#endif  // CALIB_CALIB_TESTING_TRUTH_ERROR_H_
