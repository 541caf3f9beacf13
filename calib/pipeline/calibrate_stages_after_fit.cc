// The stages of Calibrate after the sensor fits (calibrate_stages.h): the
// direct refinement, loop closure, the curves' uncertainty and the
// validation. The earlier stages are in calibrate_stages.cc.
#include <algorithm>
#include <cmath>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "calib/check.h"
#include "calib/pipeline/calibrate_stages.h"
#include "calib/pipeline/direct_refine.h"
#include "calib/pipeline/loop/loop_consistency.h"

namespace calib::pipeline {
namespace {

constexpr double kDeg = M_PI / 180;

}  // namespace

// 6b. Each final curve's 1-sigma band and zero 1-sigma (uncertainty.h), from
// the sensor fit's pairs against the curve after refinement and loop closure.
absl::Status CalibrationRun::Uncertainty() {
  if (raw_pairs.empty()) return absl::OkStatus();
  ParallelFor(options.threads, n, [&](int, int64_t chunk) {
    const int k = static_cast<int>(chunk);
    JointResult& j = result.joints[k];
    if (!j.fitted) return;
    UncertaintyOptions uo = options.uncertainty;
    uo.outlier_threshold_deg =
        std::max(options.sensor_fit.outlier_threshold_deg, 5 * j.median_angle_sigma_deg);
    absl::StatusOr<CurveUncertainty> u = EstimateCurveUncertainty(
        result.calibration[k], j.raw_min, j.raw_max, raw_pairs[k], angle_pairs[k], sigma_pairs[k],
        zero_gauge_sigma_rad[k], uo);
    if (!u.ok()) {
      j.warnings.push_back(absl::StrCat("uncertainty_unavailable: ", u.status().message()));
      return;
    }
    j.sigma_band = u->band;
    j.sigma_rms_deg = u->band_rms_deg;
    j.zero_sigma_deg = u->zero_sigma_deg;
  });
  return absl::OkStatus();
}

// 5b. Direct refinement: affine corrections of the fitted curves, the
// transform and the sites, from the markers with the sensors' angles.
absl::Status CalibrationRun::Refinement() {
  if (!options.direct_refinement) return absl::OkStatus();
  std::vector<uint8_t> refine(n, 0);
  for (int k = 0; k < n; ++k) refine[k] = result.joints[k].fitted ? 1 : 0;
  int64_t total = 0;
  for (const TrackedSession& t : tracked->sessions) total += static_cast<int64_t>(t.frames.size());
  const int64_t stride =
      std::max<int64_t>(1, (total + options.max_refine_frames - 1) / options.max_refine_frames);
  std::vector<RefineFrame> frames;
  int64_t counter = 0;
  for (size_t si = 0; si < tracking.size(); ++si) {
    const TrackingInput& in = inputs[si];
    const TrackedSession& t = tracked->sessions[si];
    const SessionData& s = *tracking[si];
    for (size_t i = 0; i < t.frames.size(); ++i) {
      if (counter++ % stride != 0) continue;
      RefineFrame rf;
      rf.mocap_m.resize(3, markers);
      rf.visible.assign(markers, 0);
      int seen = 0;
      for (int m = 0; m < markers; ++m) {
        const int c = in.marker_columns[m];
        if (c < 0) continue;
        const size_t cell = static_cast<size_t>(t.frames[i]) * s.num_markers() + c;
        if (!s.visible[cell]) continue;
        rf.visible[m] = 1;
        ++seen;
        for (int a = 0; a < 3; ++a) rf.mocap_m(a, m) = s.positions_m[3 * cell + a];
      }
      rf.raw = fit_raw_by_session[si].col(static_cast<Eigen::Index>(i));
      rf.fixed_angle_rad = t.angles_rad.col(static_cast<Eigen::Index>(i));
      bool usable = seen >= options.tracking.min_visible_markers;
      for (int k = 0; k < n && usable; ++k) usable = !refine[k] || std::isfinite(rf.raw[k]);
      if (usable) frames.push_back(std::move(rf));
    }
  }
  DirectRefineOptions ro = options.refine;
  ro.keep_going = [&](int iteration) {
    return Report(Stage::kRefinement, std::min(1.0, iteration / 15.0));
  };
  ro.marker_noise_m = options.tracking.marker_noise_m;
  ro.loss_scale_m = options.tracking.loss_scale_m;
  SiteTransformState state = tracked->state;
  state.sites = result.sites;
  absl::StatusOr<DirectRefineSummary> refined =
      RefineOnMarkers(*kin, priors, frames, refine, ro, &state, &result.calibration, options.threads);
  if (!refined.ok() && refined.status().code() == absl::StatusCode::kCancelled) {
    return refined.status();
  }
  if (!refined.ok()) {
    result.warnings.push_back(
        absl::StrCat("direct refinement skipped: ", refined.status().message()));
  } else {
    result.refinement_iterations = refined->iterations;
    result.refinement_frames = static_cast<int>(frames.size());
    if (!refined->converged) {
      result.warnings.push_back(absl::StrFormat(
          "not_converged: refinement stopped at its cap of %d iterations (refine.max_iterations) "
          "before its tolerance; curves, sites and transform may be off",
          ro.max_iterations));
    }
    result.rotation = state.rotation;
    result.translation_m = state.translation_m;
    result.sites = state.sites;
    for (int m = 0; m < markers; ++m) {
      result.site_shift_m[m] = (result.sites[m] - priors.measured[m]).norm();
    }
    for (int k = 0; k < n; ++k) {
      result.joints[k].refine_offset_rad = refined->offset_rad[k];
      result.joints[k].refine_gain = refined->gain[k];
    }
  }
  return absl::OkStatus();
}

// 6. Loop closure for the thumb base joints.
absl::Status CalibrationRun::LoopClosure() {
  if (!have_loops || !options.use_loop_closure) return absl::OkStatus();
  LoopClosureOptions lo = options.loop_closure;
  lo.clock_offset_s = result.clock_offset_s;
  absl::StatusOr<LoopClosureResult> loop =
      FitLoopClosure(*kin, *sessions, lo, &result.calibration, options.threads);
  if (!loop.ok()) {
    result.warnings.push_back(absl::StrCat("loop closure skipped: ", loop.status().message()));
  } else {
    for (const LoopClosureJoint& lj : loop->joints) {
      JointResult& j = result.joints[lj.joint];
      j.loop_corrected = true;
      j.loop_offset_rad = lj.offset_rad;
      j.loop_gain = lj.gain;
      // Without a tracking fit the correction rests on the jig table alone:
      // the loop sessions then decide the whole curve, which the user should know.
      if (!j.fitted) {
        j.warnings.push_back(absl::StrFormat(
            "loop_corrected_manual: the tracking fit did not run (%s), so loop closure "
            "corrected the manual table (offset %.2f deg, gain %.4f)",
            JointStatusName(j.status), lj.offset_rad / kDeg, lj.gain));
      }
    }
    for (const std::string& w : loop->warnings) result.warnings.push_back("loop closure: " + w);
    result.loop_closure = *std::move(loop);
  }
  return absl::OkStatus();
}

// Each fitted joint's change against its manual curve, then (7.) the loop
// test, manual vs new.
absl::Status CalibrationRun::Validation() {
  // Change against the manual curve over each fitted joint's covered range.
  for (int k = 0; k < n; ++k) {
    JointResult& j = result.joints[k];
    if (!j.fitted) continue;
    for (int i = 0; i <= 100; ++i) {
      const double raw = j.raw_min + (j.raw_max - j.raw_min) * i / 100;
      j.max_change_vs_manual_deg = std::max(
          j.max_change_vs_manual_deg,
          std::abs(result.calibration[k].AngleDegFromRaw(raw) - manual[k].AngleDegFromRaw(raw)));
    }
  }

  std::vector<std::vector<SigmaPoint>> bands(static_cast<size_t>(n));
  for (int k = 0; k < n; ++k) bands[static_cast<size_t>(k)] = result.joints[k].sigma_band;
  LoopTestOptions to;
  to.clock_offset_s = result.clock_offset_s;
  to.max_frames = options.loop_test_max_frames;
  to.series_max_points = options.max_plot_samples;
  for (const SessionData& s : *sessions) {
    if (s.kind != SessionKind::kLoopClosure) continue;
    if (!Report(Stage::kValidation, 0)) {
      return StageCancelled(Stage::kValidation);
    }
    absl::StatusOr<LoopTestStats> before = RunLoopTest(*kin, s, manual, to);
    absl::StatusOr<LoopTestStats> after = RunLoopTest(*kin, s, result.calibration, to);
    if (!before.ok() || !after.ok()) {
      result.warnings.push_back(
          absl::StrCat("loop test of session ", s.id,
                       " skipped: ", (before.ok() ? after.status() : before.status()).message()));
      continue;
    }
    // Same session and options: the same frames, so one time axis serves
    // both. Should the two runs ever keep different frames, the comparison
    // is not like for like: skipped with a warning rather than trusted.
    if (before->series_time_s != after->series_time_s) {
      result.warnings.push_back(absl::StrCat("loop test of session ", s.id,
                                             " skipped: the manual and the new tables were "
                                             "evaluated on different frames"));
      continue;
    }
    LoopValidation v{s.id, *std::move(before), *std::move(after), std::nullopt};
    LoopConsistencyOptions co;
    co.clock_offset_s = result.clock_offset_s;
    absl::StatusOr<LoopConsistency> c =
        CheckLoopConsistency(*kin, s, result.calibration, bands, co);
    if (c.ok()) {
      v.consistency = *std::move(c);
    } else {
      result.warnings.push_back(absl::StrCat("loop consistency of session ", s.id,
                                             " not computed: ", c.status().message()));
    }
    result.loop_test.push_back(std::move(v));
  }
  std::vector<LoopConsistency> pairs;
  for (const LoopValidation& v : result.loop_test) {
    if (v.consistency.has_value()) pairs.push_back(*v.consistency);
  }
  if (std::optional<std::string> w = LoopMismatchWarning(pairs)) result.warnings.push_back(*w);
  return absl::OkStatus();
}


}  // namespace calib::pipeline
