// Steps 3-4 of the pipeline (paper III-B) on the tracking sessions: the
// initial transform by Procrustes, the joint estimation of sites, transform and
// the per-frame angles (SolveBundle, which replaces the paper's alternation),
// and a final pose pass (PoseSolver) over the frames the sensor fit uses.
//
// Frame selection, for speed: the joint solve estimates ~80 shared
// unknowns (transform, sites), for which ~1500 frames spread over the
// sessions, every joint's range and every marker carry the information
// (first a coarse solve on a few hundred of them); only the final pass,
// whose per-frame angles feed the sensor fits, visits many frames.
//
// Validity: a frame's estimate of joint k is used downstream only when the
// solve converged, k is not held at a joint limit, and its 1-sigma from the
// markers (PoseSolver::AngleSigmas) is at most max_angle_sigma_rad. Occlusion
// of the markers distal to k, or a ghost among them, raises that sigma, so
// such frames drop out of k's fit without any joint-specific rule.
//
// Example:
//   absl::StatusOr<TrackingResult> t = SolveTracking(kin, inputs, options, progress);
//   const TrackedSession& s = t->sessions[0];
//   if (s.valid(f, k)) pairs.push_back({raw, s.angles_rad(k, f)});
#ifndef CALIB_CALIB_PIPELINE_TRACKING_SOLVE_H_
#define CALIB_CALIB_PIPELINE_TRACKING_SOLVE_H_

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "calib/pipeline/bundle_adjust.h"
#include "calib/pipeline/hand_kinematics.h"
#include "calib/pipeline/kinematic_corrections.h"
#include "calib/pipeline/kinematic_identifiability.h"
#include "calib/pipeline/model_consistency.h"
#include "calib/pipeline/pose_solver.h"
#include "calib/pipeline/session_data.h"
#include "calib/thread_budget.h"
#include "calib/pipeline/stage.h"

namespace calib::pipeline {

// Reports progress of a stage in [0, 1]; returning false cancels the run.
using ProgressFn = std::function<bool(Stage stage, double fraction)>;

enum class KinematicIdentification { kOff, kAuto, kAlways };

struct TrackingOptions {
  // Mocap noise per axis, 1 sigma (> 0).
  double marker_noise_m = 0.0005;
  // Cauchy scale on a marker's 3D residual (> 0), in both steps.
  double loss_scale_m = 0.003;
  // Scale of the first, coarse joint solve (> 0; tracking_solve.cc): 30 mm
  // keeps markers whose measured sites are ~1 cm off at full weight while
  // their sites move, and still discounts ghosts 30-300 mm away.
  double wide_loss_scale_m = 0.03;
  // Frames of the joint solve (>= 50): an even stride of this many over all
  // sessions, plus frames for any joint range bin or marker the stride
  // covers poorly (tracking_solve.cc, ChooseAlignmentFrames). 1500 gave the
  // same accuracy as 3000 on engine_bench seeds 7 and 11 (sites within
  // 0.001 mm, transform within 0.003 deg) in half the time.
  int max_alternation_frames = 1500;
  // Frames (every k-th alignment frame) of the first, coarse joint solve
  // (>= 50; tracking_solve.cc).
  int coarse_frames = 500;
  // Frames per session of the final pass (>= 50): every frame up to this,
  // else an even stride.
  int max_fit_frames_per_session = 15000;
  // Iterations of the joint solve of sites, transform and angles (>= 1;
  // bundle_adjust.h); stops early when the objective falls by less than
  // alternation_tolerance (relative, >= 0) in an iteration.
  int max_alternation_rounds = 100;
  double alternation_tolerance = 1e-7;
  // Or when a step moves the transform and sites by less than this many of
  // their standard errors (BundleOptions::step_tolerance_sigma, >= 0); the
  // coarse solve only has to land within reach of the final scale.
  double step_tolerance_sigma = 0.25;
  double coarse_step_tolerance_sigma = 3.0;
  // A frame's angle is valid for the fit only at or below this 1-sigma (> 0):
  // 8 deg: on the built-in hand a fully visible finger's J1/J2 have ~2 deg
  // per frame (the middle marker sits 17 mm from J2's axis, and with J1 near
  // 0 the extension tip only sees J1 + J2), J3/J4 less; a joint whose distal
  // markers are occluded jumps to tens of degrees or infinity. Per-frame
  // noise averages out in the fit; what must not happen is selection by a
  // sigma computed at the noisy estimate: at 3 deg the frames kept near J2's
  // ill-conditioned poses were those whose noise happened to push away from
  // them, and the J2 curves came out 1-6 deg off (measured; 0.07-0.3 deg at
  // 8 deg).
  double max_angle_sigma_rad = 8.0 * 3.14159265358979 / 180;
  // A frame takes part only with at least this many visible markers (>= 3).
  int min_visible_markers = 6;
  // Residual above which a marker sample counts as an outlier (ghost) in the
  // reported statistics (> 0).
  double outlier_threshold_m = 0.01;
  PoseSolverOptions pose;
  // Limit margin of all solves (PoseSolverOptions::limit_margin, >= 0).
  double limit_margin_rad = 0.1;
  // Kinematic identification: a second joint solve that also estimates
  // every hinge sensor joint's axis tilt and shift (kinematic_corrections.h)
  // with priors from model_tolerance; the combinations the identifiability
  // analysis finds determined are kept, the rest set to nominal, and the
  // final pass (and every later stage) uses the corrected model. kAuto runs
  // it only when the nominal model does not fit the markers
  // (model_consistency.h): on a hand that matches its MJCF, corrections
  // would only add their own noise.
  KinematicIdentification identification = KinematicIdentification::kAuto;
  // Frames of the identification solve (>= 50): every k-th alignment frame
  // (tracking_solve.cc). The solve has ~120 more shared unknowns than the
  // fine one, and its cost grows with frames x unknowns^2.
  int identification_frames = 1500;
  // Step tolerance of the identification solve (BundleOptions::
  // step_tolerance_sigma, >= 0): its ~200 shared unknowns crawl for several
  // steps below a sigma each.
  double identification_step_tolerance_sigma = 1.0;
  ModelTolerance model_tolerance;
  IdentifiabilityOptions identifiability;
  ConsistencyOptions consistency;
  // For bench/bundle_solver_bench.cc, which solves the same problem with
  // another solver: when set, called once with the fine joint solve's inputs
  // just before it runs (its frames and starting state, its options, the
  // priors, and each frame's (input index, session frame)). It only looks:
  // the solve and the result are the same with or without it.
  std::function<void(const AlignmentFrames& frames, const SiteTransformState& start,
                     const BundleOptions& bundle, const SitePriors& priors,
                     const std::vector<std::pair<int, int64_t>>& frame_sources)>
      inspect_fine_bundle;
  // OK, or INVALID_ARGUMENT naming the field, its value and the rule.
  absl::Status Validate() const;
};

// One tracking session as the solver sees it.
struct TrackingInput {
  const SessionData* session = nullptr;
  // Session marker column of each spec marker, or -1 when the session does
  // not have it.
  std::vector<int> marker_columns;
  // Initial angles (joints x frames, spec.sensors order): the manual
  // calibration of the resampled raw values; NaN where unknown.
  Eigen::MatrixXd initial_angles_rad;
};

struct TrackedSession {
  std::vector<int64_t> frames;       // session frame indices of the final pass
  Eigen::MatrixXd angles_rad;        // joints x frames.size()
  Eigen::MatrixXd sigma_rad;         // joints x frames.size(), 1-sigma (inf = unseen)
  std::vector<uint8_t> valid_flags;  // [frame][joint]
  bool valid(size_t i, int joint) const {
    return valid_flags[i * static_cast<size_t>(angles_rad.rows()) + joint] != 0;
  }
};

struct MarkerStats {
  int64_t visible_samples = 0;  // in the final pass
  int64_t outlier_samples = 0;  // residual above outlier_threshold_m
  double rms_m = 0;             // over the non-outlier samples
};

// What kinematic identification found (TrackingOptions::identify_kinematics).
struct KinematicEstimate {
  KinematicParameters params;
  // The corrections kept (the identified combinations; the rest zero), and
  // the joint solve's own estimate before that projection.
  Eigen::VectorXd values;
  Eigen::VectorXd unprojected_values;
  KinematicIdentifiability analysis;
  // Per joint (spec.sensors order), the 1-sigma of its angles' common offset
  // (what the sensor fit takes as the zero) from the uncertainty of the
  // transform, the sites and the corrections, the model tolerance included:
  // a combination the markers cannot see (e.g. a middle link's position
  // across the finger, which trades the PIP and DIP zeros) is as uncertain
  // as the tolerance says.
  Eigen::VectorXd zero_sigma_rad;
  // The nominal model corrected by `values`; shared so that kinematics
  // built on it (HandKinematics keeps a pointer) can outlive this result.
  std::shared_ptr<const ComposedModel> corrected;
};

struct TrackingResult {
  SiteTransformState state;  // transform and sites
  // Median of (marker angle - manual angle) per joint over the alignment
  // frames: how far off the manual calibration's zero is.
  Eigen::VectorXd joint_offsets_rad;
  std::vector<TrackedSession> sessions;
  int rounds = 0;  // iterations of the joint solve
  bool converged = false;
  std::vector<double> cost_history;  // objective after each accepted iteration
  int alternation_frames = 0;
  std::vector<MarkerStats> markers;  // spec order
  // The nominal model's consistency with the markers (after the fine joint
  // solve), and the corrected model's when identification ran.
  ModelConsistency consistency;
  std::optional<ModelConsistency> corrected_consistency;
  // Set when identification ran; the final pass used its model.
  std::optional<KinematicEstimate> kinematics;
  double residual_rms_m = 0;         // all non-outlier samples
  // Per-frame solve statistics of the final pass.
  int64_t final_frames = 0;
  double mean_iterations = 0;
  double mean_fk_evaluations = 0;
  double final_pass_seconds = 0;
};

// Errors: INVALID_ARGUMENT for bad options or inputs; FAILED_PRECONDITION
// when too few frames have min_visible_markers markers, or Procrustes fails;
// CANCELLED when progress returns false. The final pass runs its frames
// in parallel on the slots `threads` can spare (null: the caller alone);
// progress is called on the calling thread only.
absl::StatusOr<TrackingResult> SolveTracking(const HandKinematics& kin,
                                             const std::vector<TrackingInput>& inputs,
                                             const SitePriors& priors,
                                             const TrackingOptions& options,
                                             const ProgressFn& progress,
                                             ThreadBudget* threads = nullptr);

}  // namespace calib::pipeline

#endif  // CALIB_CALIB_PIPELINE_TRACKING_SOLVE_H_
