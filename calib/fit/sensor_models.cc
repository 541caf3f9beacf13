#include "calib/fit/sensor_models.h"

#include <algorithm>

namespace calib::fit {

double RationalHallModel::RationalAngleRad(double raw) const {
  const double x = X(raw);
  const double num = ((p[0] * x + p[1]) * x + p[2]) * x + p[3];
  const double den = (x + q[0]) * x + q[1];
  return num / den;
}

double RationalHallModel::RationalSlope(double raw) const {
  const double x = X(raw);
  const double num = ((p[0] * x + p[1]) * x + p[2]) * x + p[3];
  const double dnum = (3 * p[0] * x + 2 * p[1]) * x + p[2];
  const double den = (x + q[0]) * x + q[1];
  const double dden = 2 * x + q[0];
  return (dnum * den - num * dden) / (den * den) / sigma;
}

double RationalHallModel::AngleRadFromRaw(double raw) const {
  if (raw < raw_min) return RationalAngleRad(raw_min) + (raw - raw_min) * RationalSlope(raw_min);
  if (raw > raw_max) return RationalAngleRad(raw_max) + (raw - raw_max) * RationalSlope(raw_max);
  return RationalAngleRad(raw);
}

double RationalHallModel::MinDenominator(double raw_lo, double raw_hi) const {
  double lo = X(raw_lo), hi = X(raw_hi);
  if (lo > hi) std::swap(lo, hi);
  const double x = std::clamp(-q[0] / 2, lo, hi);
  return (x + q[0]) * x + q[1];
}

}  // namespace calib::fit
