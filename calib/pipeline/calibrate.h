// Calibrate: the whole calibration pipeline (paper III-A..E and the IV-A
// loop test) on in-memory sessions. The server runs it as a job.
//
// Stages (stage.h; one function each, calibrate_stages.h; each reports
// progress from 0 and is timed in CalibrationResult::stage_times):
//  0. before any stage, gross outliers (gross_outliers.h) dropped from every
//     session, each drop named in the warnings;
//  1. kTimeAlignment: sensor raw values resampled at mocap timestamps, at a
//     known clock offset or (first) at 0;
//  2.   and the initial guess: angles from the manual calibration, transform
//     by Procrustes;
//  3. kAlignment: sites, transform and per-frame angles estimated together
//     (bundle_adjust.h), then kPoses (progress only, timed with kAlignment):
//     the per-frame angles of every frame the fit uses (tracking_solve.h);
//  4. kClockOffset: estimated from marker angles vs manual sensor angles
//     when not given (align/clock_offset.h), and the raw values resampled at
//     it;
//  5. kSensorFit: per joint, affine (potentiometer) or rational (Hall)
//     fitted to (raw, marker angle) pairs, started from the manual table;
//     then kRefinement: each fitted curve's affine correction, the
//     transform and the sites, fitted to the markers with the angles the
//     sensors give (direct_refine.h; removes the per-frame estimates' bias);
//  6. kLoopClosure: affine corrections of the thumb base joints from the
//     LOOP_CLOSURE sessions (loop/loop_closure_fit.h);
//  7. kValidation: each fitted curve's change against the manual one, and
//     the fingertip loop test, manual vs new, per session.
//
// Degenerate input: an error for what makes the whole run meaningless (no
// tracking session, too few frames, a clock offset that cannot be
// estimated); a per-joint status for what spoils one joint (its markers never
// seen, it never moved, its fit diverged), in which case that joint keeps its
// manual calibration and the result says why.
//
// Threads: the caller's, plus what its options.threads budget can spare
// for the parallel passes (never more than the budget's slots in all).
//
// Example:
//   absl::StatusOr<CalibrationResult> r = Calibrate(composed, sessions, {}, nullptr);
//   for (const JointResult& j : r->joints) std::printf("%s %s\n", j.joint.c_str(),
//   JointStatusName(j.status).data());
#ifndef CALIB_CALIB_PIPELINE_CALIBRATE_H_
#define CALIB_CALIB_PIPELINE_CALIBRATE_H_

#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "calib/align/clock_offset.h"
#include "calib/compose.h"
#include "calib/fit/sensor_fit.h"
#include "calib/pipeline/direct_refine.h"
#include "calib/pipeline/gross_outliers.h"
#include "calib/pipeline/joint_calibration.h"
#include "calib/pipeline/loop/loop_closure_fit.h"
#include "calib/pipeline/loop/loop_consistency.h"
#include "calib/pipeline/loop/loop_test.h"
#include "calib/pipeline/session_data.h"
#include "calib/pipeline/stage.h"
#include "calib/pipeline/tracking_solve.h"
#include "calib/pipeline/uncertainty.h"
#include "calib/thread_budget.h"

namespace calib::pipeline {

struct CalibrationOptions {
  // Sensor clock minus mocap clock, seconds; estimated when absent.
  std::optional<double> clock_offset_s;
  // Running median over each sensor stream's samples before any read (odd,
  // in [1, 15]; align/resample.h): removes single-sample ADC spikes. The
  // clock-offset search reads the filtered stream (clock.median_window is
  // not applied again).
  int median_window = 3;
  TrackingOptions tracking;
  align::ClockOffsetOptions clock;
  // Per joint the loss scale and outlier threshold are raised to 1.5x and 5x
  // the median per-frame angle sigma when that is larger (a finger's J1/J2
  // are ~2 deg per frame on the built-in hand).
  fit::SensorFitOptions sensor_fit;
  // At most this many (raw, angle) pairs per joint go into its fit, evenly
  // strided in time (>= 50). The fits' error is bias, not noise: measured on
  // the reference session, 6000 pairs fit as well as 14000, and the rational
  // (Hall) fits cost time in proportion.
  int max_fit_samples = 6000;
  // At most this many of those pairs per joint are kept in the result for
  // plots (JointResult::fit_samples; >= 0), and at most this many points of
  // each loop test's contact error over time (LoopTestStats::series_*).
  int max_plot_samples = 400;
  // Direct refinement (direct_refine.h) of every fitted joint, on at most
  // max_refine_frames frames (>= 50) strided over the final pass's frames.
  bool direct_refinement = true;
  int max_refine_frames = 5000;
  DirectRefineOptions refine;  // its noise and loss scale come from tracking
  // Loop closure runs when LOOP_CLOSURE sessions are given and this is true.
  bool use_loop_closure = true;
  LoopClosureOptions loop_closure;
  // A joint with more than this fraction of its raw values outside its manual
  // table's raw range carries the warning "raw_outside_table" (in [0, 1]).
  // Jig tables often stop short of the range, so only a large share is worth
  // a warning; the fraction itself is always in the result.
  double raw_outside_table_warning_fraction = 0.2;
  // A joint whose zero the site priors fix only to worse than this (1 sigma,
  // > 0) carries the warning "weak_zero" (JointResult::zero_gauge_sigma_deg).
  double max_zero_sigma_deg = 0.25;
  // Each fitted curve's 1-sigma band and zero 1-sigma (uncertainty.h); its
  // outlier threshold is the sensor fit's per joint.
  UncertaintyOptions uncertainty;
  // Frames per loop session in the validation (0 = all).
  int loop_test_max_frames = 5000;
  // Values no hand could produce (a marker metres off, raw far outside the
  // joint's range), dropped before everything else and named in the
  // warnings ("gross_outlier: ...").
  GrossOutlierOptions gross_outliers;
  // Where parallel passes lease extra threads (thread_budget.h; not owned,
  // must outlive the call). Null: the calling thread does all the work. The
  // caller holds its own base slot.
  ThreadBudget* threads = nullptr;
  // OK, or INVALID_ARGUMENT naming the field (with its sub-struct), its
  // value and the rule.
  absl::Status Validate() const;
};

struct JointResult {
  std::string joint;
  SensorKind kind = SensorKind::kPotentiometer;
  // kOk, or why the joint kept its manual calibration: kNoSensorStream,
  // kUnobserved (no frame gave a valid marker angle), kFitFailed.
  JointStatus status = JointStatus::kOk;
  std::string message;  // the reason in words, when status != kOk
  bool fitted = false;
  // Fit quality (fitted joints): residual RMS over inliers (deg), samples,
  // fraction of the joint range covered, raw range covered.
  double residual_rms_deg = 0;
  int num_samples = 0;
  double covered_range_fraction = 0;
  double raw_min = 0, raw_max = 0;
  double fit_seconds = 0;  // wall time of the sensor fit
  int fit_iterations = 0;  // its last pass's iterations
  // Median per-frame 1-sigma of the marker angle over the samples (deg).
  double median_angle_sigma_deg = 0;
  // Fraction of the joint's raw samples outside the manual table's raw range
  // (where the driver extrapolates).
  double raw_outside_table_fraction = 0;
  // 1-sigma of the joint's zero, deg: for a fitted joint the final curve's
  // (uncertainty.h: the fit's share and the gauge's together); otherwise the
  // gauge's alone.
  double zero_sigma_deg = 0;
  // Its share that only the site priors determine (an exact gauge,
  // docs/design.md; 0 when the data fix it), deg. On the built-in hand: 0.09
  // for each J1 (its extension tip's 0.2 mm), 0.5 for WRJ2 (only the four
  // forearm markers' 2 mm priors fix the transform's rotation about its
  // axis), 0 for the rest.
  double zero_gauge_sigma_deg = 0;
  // A fitted curve's 1-sigma band over [raw_min, raw_max] (deg) and its RMS;
  // empty / 0 when unfitted or when the covariance failed (then the warning
  // "uncertainty_unavailable").
  std::vector<SigmaPoint> sigma_band;
  double sigma_rms_deg = 0;
  // Largest |new - manual| over the covered raw range (deg).
  double max_change_vs_manual_deg = 0;
  // Direct refinement's correction of the fitted curve (0 / 1 if none).
  double refine_offset_rad = 0, refine_gain = 1;
  // Loop-closure correction (thumb base joints only).
  bool loop_corrected = false;
  double loop_offset_rad = 0, loop_gain = 1;
  std::vector<std::string> warnings;
  // An even subset in time order (at most CalibrationOptions::max_plot_samples)
  // of the (raw, marker-estimated angle) pairs the sensor fit saw, for plots.
  std::vector<CalibrationPoint> fit_samples;
};

struct LoopValidation {
  std::string session_id;
  LoopTestStats manual;
  LoopTestStats calibrated;
  // The new calibration's contact residual against what noise and the
  // curves' uncertainty predict (loop_consistency.h); unset when it could
  // not be computed (a warning says why).
  std::optional<LoopConsistency> consistency;
};

struct StageTime {
  Stage stage = Stage::kTimeAlignment;
  double seconds = 0;
};

struct CalibrationResult {
  std::vector<JointResult> joints;            // spec.sensors order
  std::vector<JointCalibration> calibration;  // the new calibration, same order
  // mocap -> model transform and the identified sites (body frames).
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation_m = Eigen::Vector3d::Zero();
  std::vector<Eigen::Vector3d> sites;
  std::vector<double> site_shift_m;  // |identified - measured| per marker
  std::vector<MarkerStats> markers;  // residuals, spec.markers order
  double residual_rms_m = 0;
  // Clock offset used, and the estimate's details when it was estimated.
  double clock_offset_s = 0;
  bool clock_offset_estimated = false;
  std::optional<align::ClockOffsetEstimate> clock_estimate;
  // The tracking stage's figures and per-frame angles (for plots).
  TrackingResult tracking;
  int refinement_iterations = 0;  // 0 when it did not run
  int refinement_frames = 0;
  std::optional<LoopClosureResult> loop_closure;
  std::vector<LoopValidation> loop_test;
  std::vector<std::string> warnings;
  std::vector<StageTime> stage_times;  // the stages run, in order
};

// Errors: INVALID_ARGUMENT for bad options or sessions (naming the session
// and field) or a robot config the engine cannot use; FAILED_PRECONDITION
// for no TRACKING session, too few usable frames, or a clock offset that
// cannot be estimated (pass clock_offset_s); CANCELLED when progress returns
// false.
absl::StatusOr<CalibrationResult> Calibrate(const ComposedModel& composed,
                                            const std::vector<SessionData>& sessions,
                                            const CalibrationOptions& options,
                                            const ProgressFn& progress);

}  // namespace calib::pipeline

#endif  // CALIB_CALIB_PIPELINE_CALIBRATE_H_
