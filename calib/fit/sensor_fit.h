// FitSensor: one joint's sensor calibration from (raw count, angle) pairs,
// the paper's step III-D/E (issue 4, step 5).
//
// Purpose: the pipeline estimates each joint's angle per mocap frame; this
// fits the sensor model (affine for a potentiometer, the rational model of
// sensor_models.h for a Hall sensor) to those pairs, robustly (sensor spikes
// and bad angle estimates must not bias it), and says how good the fit is.
//
// Method:
//  - Residuals are in degrees; the loss is Huber (default) or Cauchy with
//    scale loss_scale_deg (0.5 deg: a few times the ~0.1 deg noise of a
//    marker-based angle, far below a 300+ count spike, i.e. >= 10 deg).
//  - Affine: iteratively reweighted least squares (closed-form weighted LS per
//    step) on the robust loss; Huber is convex, so the start does not matter.
//  - Rational: mu, sigma fixed to the mean/std of the raws; p, q by Ceres,
//    started from a least-squares fit of the manual curve `start` (or, when
//    null, of the robust affine fit) over the observed raw range. The
//    denominator is parametrised as (x - c)^2 + e^2 + kDenominatorFloor, so it
//    is positive for every x (no real root anywhere); the result is checked
//    again analytically before it is returned.
//  - Two passes: the second refits on the inliers of the first
//    (|residual| <= outlier_threshold_deg), so spikes clamped at 0 / 4095 do
//    not stretch mu, sigma or the covered raw range. For the rational model,
//    pass 1 fits the rational form between the 2nd and 98th raw percentiles
//    only (linear extension beyond, so spikes beyond the true range cannot
//    bend it), and a Hall inlier must also lie within 10% of that span of it.
//    Rational pass 1 runs on an even subset of at most 1500 samples, and
//    pass 2 starts from its result (re-expressed in pass 2's mu, sigma).
//
// Errors (never garbage): InvalidArgument for bad options, mismatched sizes,
// a NaN/inf value or an empty/inverted joint range; FailedPrecondition for
// too few samples (or inliers), a joint that never moved (robust raw span
// below min_raw_span_counts) and a diverging fit (Ceres failed, a non-finite
// or non-positive denominator, or a curve outside +-2 pi on the range).
//
// Example:
//   auto fit = FitSensor(SensorKind::kHall, raw, angle_rad, {lower, upper}, {}, &manual);
//   if (!fit.ok()) return fit.status();
//   double angle = fit->AngleRadFromRaw(2100);
//   LOG(INFO) << fit->residual_rms_deg << " deg over " << fit->covered_range_fraction;
#ifndef CALIB_CALIB_FIT_SENSOR_FIT_H_
#define CALIB_CALIB_FIT_SENSOR_FIT_H_

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "calib/fit/manual_calibration.h"
#include "calib/fit/sensor_models.h"
#include "calib/robot_spec.h"

namespace calib::fit {

enum class RobustLoss { kHuber, kCauchy };

struct SensorFitOptions {
  RobustLoss loss = RobustLoss::kHuber;
  // Scale of the robust loss, degrees (> 0): residuals beyond it count less.
  double loss_scale_deg = 0.5;
  // A sample is an inlier when |residual| <= this, degrees (>= loss_scale_deg).
  double outlier_threshold_deg = 3.0;
  // Iteration cap of IRLS (affine) and of each Ceres solve (rational), >= 1.
  // Hitting it adds the warning "not_converged" (the fit is still returned:
  // the rational fit creeps along a shallow valley; on the built-in hand it
  // is within 0.15 deg of the truth even then).
  int max_iterations = 500;
  // The rational fit stops when an iteration lowers its cost by less than a
  // step of this many standard errors would (> 0; sensor_fit.cc): 0.3 halved
  // the J4s' iterations on engine_bench (105-124 against 210-271) with their
  // curves within 0.002 deg of the fit at Ceres' default tolerance.
  double resolution_sigma = 0.3;
  // Fewer samples (or inliers) than this is an error, >= 8 (rational: 6 unknowns).
  int min_samples = 20;
  // Span of the raw values between their 1st and 99th percentiles below which
  // the joint "never moved" (an error), counts, > 0.
  double min_raw_span_counts = 20.0;
  // Below this fraction of the joint range covered by inlier angles the fit
  // carries the warning "low_coverage", in [0, 1].
  double min_covered_range_fraction = 0.5;

  // OK, or InvalidArgument naming the field, its value and the rule.
  absl::Status Validate() const;
};

// The joint's limits, radians (lower < upper).
struct FitJointRange {
  double lower_rad = 0;
  double upper_rad = 0;
};

struct SensorFit {
  SensorKind kind = SensorKind::kPotentiometer;
  AffineModel affine;          // used when kind == kPotentiometer
  RationalHallModel rational;  // used when kind == kHall

  // The fitted curve (see sensor_models.h for the Hall extrapolation).
  double AngleRadFromRaw(double raw) const;
  // `n` >= 2 points of the curve over [raw_min, raw_max], degrees: the
  // comparable quantity between fits.
  std::vector<CalibrationPoint> Curve(int n) const;

  double residual_rms_deg = 0;      // over inliers
  double residual_rms_all_deg = 0;  // over every sample
  int num_samples = 0;
  int num_inliers = 0;
  double inlier_fraction = 0;
  double raw_min = 0;  // raw range covered by the inliers
  double raw_max = 0;
  // Fraction of [lower, upper] spanned by the inliers' angles, in [0, 1].
  double covered_range_fraction = 0;
  int iterations = 0;  // IRLS steps or Ceres iterations, last pass
  // e.g. "low_coverage: 0.31 of the joint range", "not_monotonic".
  std::vector<std::string> warnings;
};

// `start` is the joint's manual calibration (may be null); it only seeds the
// rational fit. raw.size() must equal angle_rad.size().
absl::StatusOr<SensorFit> FitSensor(SensorKind kind, const std::vector<double>& raw,
                                    const std::vector<double>& angle_rad,
                                    const FitJointRange& joint_range,
                                    const SensorFitOptions& options,
                                    const PiecewiseLinearCalibration* start);

}  // namespace calib::fit

#endif  // CALIB_CALIB_FIT_SENSOR_FIT_H_
