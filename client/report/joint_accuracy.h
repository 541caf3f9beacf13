// How good one joint's new calibration is, and whether it beats the manual
// table, from the result's own 1-sigma band: the report's per-joint verdict.
//
// The band (JointResult.sigma_band, calib/pipeline/uncertainty.h) is the
// engine's 1-sigma of the new curve's angle over the raw range the data
// covered. Where the manual table shares that range, the report measures
//   z(raw) = |manual(raw) - new(raw)| / sigma(raw)
// at the band's points and summarises it by its RMS and its maximum. The
// verdict reads the RMS, because that is the figure the band's honesty was
// measured on: over simulated sessions (bench/uncertainty_bench.cc, see
// uncertainty.h) a joint's true RMS error stays within 2 sigma in about 92%
// of the joints. So, with the default thresholds:
//   - z_rms >= 3: the manual table lies where the new curve's own error
//     hardly reaches: "new calibration recommended";
//   - band RMS > 1 deg (and no such difference): the data pin the curve down
//     too loosely to judge a table (a difference under ~2-3 deg cannot show):
//     "recalibrate with more range";
//   - z_rms < 2: the difference is within the new curve's own error:
//     "no measurable difference";
//   - in between: "marginal".
// Everything here is derived from the result, never from a truth.
//
// Example:
//   JointAccuracy a = AssessJoint(joint_result, &manual_table, &fresh_curve);
//   html += a.text;  // "manual differs by 6.3σ RMS (up to 9.1σ): new calibration recommended"
#ifndef CALIB_CLIENT_REPORT_JOINT_ACCURACY_H_
#define CALIB_CLIENT_REPORT_JOINT_ACCURACY_H_

#include <limits>
#include <string>

#include "calib/fit/curve_proto.h"
#include "calib/fit/manual_calibration.h"
#include "calib/v1/calibration.pb.h"

namespace calib::report {

struct VerdictThresholds {
  // z_rms at or above which the manual table is called worse (sigma).
  double recommend_z_rms = 3;
  // z_rms below which the two are called indistinguishable (sigma).
  double no_difference_z_rms = 2;
  // Band RMS above which the band is too wide to judge a table (deg).
  double max_band_rms_deg = 1.0;
  // The shared raw range must span at least this fraction of the covered
  // one (and 2 band points) for a comparison.
  double min_shared_fraction = 0.25;
};

enum class Verdict {
  kNotFitted,         // the joint kept its manual calibration
  kNoBand,            // no sigma band (uncertainty_unavailable)
  kNoManual,          // no valid manual table to compare with
  kNoSharedRange,     // the manual table covers too little of the data's range
  kNewRecommended,    // z_rms >= recommend_z_rms
  kBandTooWide,       // band RMS > max_band_rms_deg, no clear difference
  kMarginal,          // between the two z thresholds
  kNoMeasurableDifference,  // z_rms < no_difference_z_rms
};

// "new_recommended", ...: the data-verdict attribute of the page.
const char* VerdictName(Verdict verdict);

struct JointAccuracy {
  Verdict verdict = Verdict::kNotFitted;
  // The raw range both calibrations cover and the band points inside it.
  double shared_raw_min = 0, shared_raw_max = 0;
  int points = 0;
  // |manual - new| / sigma over those points: RMS and maximum (NaN when not
  // compared).
  double z_rms = std::numeric_limits<double>::quiet_NaN();
  double z_max = std::numeric_limits<double>::quiet_NaN();
  // The one-line verdict, plain text (UTF-8, "σ").
  std::string text;
};

// The sigma band of `j` at `raw`, linearly interpolated between its points;
// NaN outside them or without a band.
double SigmaAtRaw(const calib::v1::JointResult& j, double raw);

// The assessment of `j`; `manual` / `fresh` null when missing.
JointAccuracy AssessJoint(const calib::v1::JointResult& j,
                          const fit::PiecewiseLinearCalibration* manual,
                          const fit::FittedCurve* fresh, const VerdictThresholds& thresholds = {});

}  // namespace calib::report

#endif  // CALIB_CLIENT_REPORT_JOINT_ACCURACY_H_
