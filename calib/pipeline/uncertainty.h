// CurveUncertainty: a fitted joint curve's 1-sigma band over its raw range
// and the 1-sigma of its zero, in degrees (issue 12, point 5).
//
// Purpose: a user deciding whether to trust a calibration needs to know how
// far the curve can be off, per joint, and the figure must be honest: over
// many simulated sessions (bench/uncertainty_bench.cc) the true RMS error of
// a joint lies within twice the RMS of its band in 90-98% of the joints.
//
// The problem. The joint's final curve c(raw; theta) (the sensor fit with the
// direct-refinement and loop-closure corrections folded in: both are affine
// in the angle, and the affine and rational families absorb them exactly, see
// FoldedParameters in the .cc) is evaluated against the (raw_i, y_i) pairs the
// sensor fit saw, y_i the marker-estimated angle with 1-sigma s_i:
//   r_i(theta) = (c(raw_i; theta) - y_i) / s_i,
// theta = (a, b) for a potentiometer (c = a (raw - mean) + b) or
// (p1..p4, q1, q2) for a Hall sensor (sensor_models.h; mu, sigma fixed).
// Pairs with |c - y| above the outlier threshold are left out, as in the fit.
//
// The covariance. ceres::Covariance gives the Gauss-Newton bread
// B^-1 = (J^T J)^-1 at the final curve. It alone would be the covariance if
// the r_i were independent with unit variance; they are neither: the pairs
// are consecutive frames of one motion, the per-frame angle errors (pose
// solver bias, the sites' errors seen through the hand's pose) depend on the
// pose, which recurs all session long, and s_i is the per-frame noise model,
// not the scatter. The estimator is therefore the sandwich of an
// M-estimator with dependent data, with K contiguous time blocks as clusters
// (batch means; Ibragimov and Mueller, "t-statistic based correlation and
// heterogeneity robust inference", JBES 2010, use a small fixed K for
// exactly this kind of long-range dependence):
//   Cov(theta) = B^-1 M B^-1,  M = K/(K-1) sum_b (G_b - Gbar)(G_b - Gbar)^T,
//   G_b = sum_{i in block b} J_i^T r_i,   Gbar = (1/K) sum_b G_b.
// It needs neither independence nor a correct s_i (s_i only weights). Gbar
// is removed because at the pairs' own optimum sum_b G_b = 0; the final
// curve is the refinement's, whose shift away from that optimum is an
// estimate, not scatter. Measured on the built-in hand (2-minute sessions),
// the residuals' Sokal autocorrelation time gives blocks too short (46% of
// the joints within 2 sigma); K = 10 fixed blocks of the whole session, 58%.
//
// The family's bias. The affine and rational families only approximate the
// sensor (the simulator's Hall curve is a tanh). The residuals are regressed
// on [J, E], E the Legendre polynomials P_2..P_5 of the scaled raw; the
// difference d(x) between that fit and the J-only fit at x estimates the
// bias there, d(x)^2 less its own batch-means variance (so noise alone does
// not widen the band) is the squared bias, >= 0.
//
// The band. sigma(raw)^2 = j^T Cov j + bias(raw)^2 + sigma_gauge^2,
// j = dc/dtheta. sigma_gauge is the 1-sigma of the zero only the site priors
// fix (the gauge, calibrate.cc ZeroSigmas): a constant shift of every angle
// the pairs share, invisible in their residuals, so independent of the rest.
// The zero's 1-sigma is sigma at the raw value where the curve reads 0 (the
// nearest band end when 0 is outside the range). band_rms_deg is the RMS over
// the curve's angle range (each raw step weighted by the angle it spans), the
// measure the truth comparison (testing/truth_error.h) uses.
//
// Not covered (measured, bench/uncertainty_bench.cc): errors common to all
// pairs that the gauge does not describe are absorbed by the curve and
// invisible here. On the built-in hand the largest is the Hall J4s' family
// floor: the rational model fitted to the noise-free true curve is already
// 0.04-0.14 deg RMS off it, the pairs' fit about as much, and that misfit
// sits where the data are thin, so the lack-of-fit regression does not see
// it (their error is 2-3.4 band RMS, median). uncertainty_bench, 20 seeds of
// 2 minutes: 79.6% of the 480 (seed, joint) within 2 sigma; 91.5% of the
// non-J4 joints, 20% of the Hall J4s. Then a clock-offset error and
// pose-dependent marker bias that moves with the angle. The honest fix is
// the covariance of the marker-level refinement (direct_refine on Ceres).
//
// Errors: INVALID_ARGUMENT for bad options, a manual (unfitted) curve,
// mismatched sizes or an empty range; FAILED_PRECONDITION when too few pairs
// survive (fewer than 2 x blocks, or than twice the parameters) or the
// covariance is rank deficient (ceres::Covariance fails): the caller keeps
// the curve and reports the band as unavailable.
//
// Example:
//   absl::StatusOr<CurveUncertainty> u = EstimateCurveUncertainty(
//       calibration[k], j.raw_min, j.raw_max, raw, angle_rad, sigma_rad, gauge_rad, {});
//   if (u.ok()) std::printf("%.3f deg RMS, zero %.3f deg\n", u->band_rms_deg, u->zero_sigma_deg);
#ifndef CALIB_CALIB_PIPELINE_UNCERTAINTY_H_
#define CALIB_CALIB_PIPELINE_UNCERTAINTY_H_

#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "calib/pipeline/joint_calibration.h"

namespace calib::pipeline {

struct UncertaintyOptions {
  // Points of the band, evenly spaced over [raw_min, raw_max] (>= 2).
  int band_points = 21;
  // Pairs farther than this from the final curve are outliers and left out
  // (deg, > 0); the pipeline passes the sensor fit's per-joint threshold.
  double outlier_threshold_deg = 3.0;
  // Contiguous time blocks K of the batch means (>= 2): M has K - 1 degrees
  // of freedom. Few long blocks, because the angle errors depend on the
  // pose, which recurs all session long (see the .h banner).
  int blocks = 10;
  // OK, or INVALID_ARGUMENT naming the field, its value and the rule.
  absl::Status Validate() const;
};

struct SigmaPoint {
  double raw = 0;
  double sigma_deg = 0;
};

struct CurveUncertainty {
  std::vector<SigmaPoint> band;  // 1-sigma of the curve, band_points over the range
  double band_rms_deg = 0;       // RMS of band[].sigma_deg
  double zero_sigma_deg = 0;     // at the raw where the curve reads 0 (incl. the gauge)
  double gauge_sigma_deg = 0;    // the site priors' share, as passed
  // Diagnostics: pairs used, their integrated autocorrelation time (pairs),
  // the blocks, and how much wider the band is than the independent-pairs
  // bread alone would give (RMS ratio, >= 0).
  int pairs = 0;
  double autocorrelation_pairs = 0;
  int blocks = 0;
  double dependence_inflation = 0;
  // RMS over the band of the estimated bias of the curve's family (deg).
  double lack_of_fit_rms_deg = 0;
};

// `raw`, `angle_rad`, `sigma_rad`: the sensor fit's pairs in time order.
absl::StatusOr<CurveUncertainty> EstimateCurveUncertainty(
    const JointCalibration& curve, double raw_min, double raw_max, const std::vector<double>& raw,
    const std::vector<double>& angle_rad, const std::vector<double>& sigma_rad,
    double gauge_sigma_rad, const UncertaintyOptions& options);

}  // namespace calib::pipeline

#endif  // CALIB_CALIB_PIPELINE_UNCERTAINTY_H_
