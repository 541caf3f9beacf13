// Comparing two calibrations joint by joint (CompareCalibrations, calibctl
// calibration diff): how far apart are their curves over the raw range both
// cover, in degrees and in units of their combined 1-sigma.
//
// Per joint of `a` (then the joints only `b` has, NOT_COMPARABLE):
//  * NOT_COMPARABLE when either side did not fit it (JointResult.joint_status
//    not JOINT_OK), lacks its curve, or the raw ranges [raw_min, raw_max] do
//    not overlap; `reason` says which;
//  * otherwise both curves (piecewise linear through curve_points) and their
//    1-sigma (the sigma band, with zero_sigma_deg added in quadrature) are
//    evaluated at kComparePoints raws evenly over the shared range; the
//    combined sigma is sqrt(sigma_a^2 + sigma_b^2) floored at
//    kMinCombinedSigmaDeg (two manual tables have no sigma); CHANGED when
//    max |b - a| / combined sigma exceeds `threshold_sigma`, else UNCHANGED.
// The sigmas are treated as independent, which overstates the combined
// sigma of two calibrations that share sessions (their errors correlate):
// the verdict then errs towards "unchanged".
//
// Example:
//   v1::CompareCalibrationsResponse diff = CompareResults(result_a, result_b, 3.0);
//   for (const v1::JointComparison& j : diff.joints()) ...
#ifndef CALIB_SERVER_CALIBRATION_COMPARE_H_
#define CALIB_SERVER_CALIBRATION_COMPARE_H_

#include "calib/v1/calib_service.pb.h"
#include "calib/v1/calibration.pb.h"
#include "calib/v1/robot.pb.h"

namespace calib::server {

inline constexpr int kComparePoints = 200;
inline constexpr double kMinCombinedSigmaDeg = 0.01;

// The per-joint comparison above; fills joints and the counts (the names
// and threshold are the caller's to set).
v1::CompareCalibrationsResponse CompareResults(const v1::CalibrationResult& a,
                                               const v1::CalibrationResult& b,
                                               double threshold_sigma);

// A robot's manual tables as a result to compare: per sensor a JOINT_OK joint
// whose curve is its table, over the table's raw range, with zero sigma.
v1::CalibrationResult ManualTablesAsResult(const v1::RobotConfig& config);

}  // namespace calib::server

#endif  // CALIB_SERVER_CALIBRATION_COMPARE_H_
