// The stages of Calibrate (calibrate.h), one member function each, and the
// state a run carries from one to the next. Internal to calibrate.cc and
// calibrate_stages.cc; Calibrate runs them in the order declared, timing each.
#ifndef CALIB_CALIB_PIPELINE_CALIBRATE_STAGES_H_
#define CALIB_CALIB_PIPELINE_CALIBRATE_STAGES_H_

#include <Eigen/Core>
#include <optional>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "calib/pipeline/calibrate.h"
#include "calib/pipeline/hand_kinematics.h"

namespace calib::pipeline {

// What one run knows: its inputs, what each stage leaves for the later ones,
// and the result being filled. Not copyable: `tracking` and the inputs point
// into `sessions`.
//
// Each stage reads what the earlier ones left and adds to it; an error ends
// the run. Calibrate reports (stage, 0) before each.
struct CalibrationRun {
  CalibrationRun(const ComposedModel& composed, const CalibrationOptions& options,
                 const ProgressFn& progress)
      : composed(composed), spec(composed.spec), options(options), progress(progress) {}
  CalibrationRun(const CalibrationRun&) = delete;
  CalibrationRun& operator=(const CalibrationRun&) = delete;

  absl::Status TimeAlignment();
  absl::Status Alignment();
  absl::Status ClockOffset();
  absl::Status SensorFit();
  absl::Status Refinement();
  absl::Status LoopClosure();
  absl::Status Uncertainty();
  absl::Status Validation();

  // False when the caller cancelled (progress returned false).
  bool Report(Stage stage, double fraction) const { return !progress || progress(stage, fraction); }

  const ComposedModel& composed;
  const RobotSpec& spec;
  const CalibrationOptions& options;
  const ProgressFn& progress;

  // Set before the stages: the sessions without gross outliers (the input's
  // own when it had none), the TRACKING ones among them, the kinematics and
  // the manual calibration.
  const std::vector<SessionData>* sessions = nullptr;
  std::vector<const SessionData*> tracking;
  bool have_loops = false;
  std::optional<HandKinematics> kin;
  std::vector<JointCalibration> manual;
  int n = 0;        // sensor joints
  int markers = 0;  // spec markers

  // Time alignment: each tracking session's median-filtered raw stream, the
  // tracking inputs (initial angles at the seed offset) and the site priors.
  std::vector<std::vector<float>> filtered;
  std::vector<TrackingInput> inputs;
  SitePriors priors;
  // Alignment: sites, transform and the final pass's per-frame angles.
  std::optional<TrackingResult> tracked;
  // Sensor fit: raw values at the clock offset, joints x final-pass frames,
  // per tracking session (read again by the refinement).
  std::vector<Eigen::MatrixXd> fit_raw_by_session;
  // Sensor fit: per joint the (raw, marker angle, its 1-sigma) pairs the fit
  // saw, and the zero's 1-sigma from the site priors alone (rad); read again
  // by the uncertainty.
  std::vector<std::vector<double>> raw_pairs, angle_pairs, sigma_pairs;
  std::vector<double> zero_gauge_sigma_rad;

  CalibrationResult result;
};

}  // namespace calib::pipeline

#endif  // CALIB_CALIB_PIPELINE_CALIBRATE_STAGES_H_
