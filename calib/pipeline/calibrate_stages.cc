// The stages of Calibrate (calibrate_stages.h) up to the sensor fits, in the
// order they run; the later ones are in calibrate_stages_after_fit.cc.
#include "calib/pipeline/calibrate_stages.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "calib/align/resample.h"
#include "calib/check.h"
#include "calib/pipeline/direct_refine.h"
#include "calib/pipeline/model_mismatch.h"

namespace calib::pipeline {
namespace {

constexpr double kDeg = M_PI / 180;
// An extension tip whose config gives no sigma is still a machined part:
// 10 um keeps the prior finite.
constexpr double kMinSiteSigmaM = 1e-5;

// Column of `name` in `names`, or -1.
int ColumnOf(const std::vector<std::string>& names, const std::string& name) {
  for (size_t i = 0; i < names.size(); ++i) {
    if (names[i] == name) return static_cast<int>(i);
  }
  return -1;
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

// The session's raw values of every spec joint (prefiltered: `filtered`)
// resampled at the mocap timestamps of `frames` (all frames when empty) +
// offset: joints x frames, NaN where the session has no stream for the joint
// or the frame is out of the stream's span.
absl::StatusOr<Eigen::MatrixXd> ResampledRaw(const SessionData& s,
                                             const std::vector<float>& filtered,
                                             const RobotSpec& spec, double offset_s,
                                             const std::vector<int64_t>& frames,
                                             ThreadBudget* threads = nullptr) {
  std::vector<double> times;
  if (frames.empty()) {
    times = s.mocap_timestamps_s;
  } else {
    for (int64_t f : frames) times.push_back(s.mocap_timestamps_s[f]);
  }
  Eigen::MatrixXd out = Eigen::MatrixXd::Constant(static_cast<Eigen::Index>(spec.sensors.size()),
                                                  static_cast<Eigen::Index>(times.size()),
                                                  std::numeric_limits<double>::quiet_NaN());
  if (s.num_samples() == 0 || s.num_joints() == 0) return out;
  align::ResampleOptions no_filter;
  no_filter.median_window = 1;  // `filtered` is already
  absl::StatusOr<align::ResampledStream> r =
      align::ResampleStream(s.sensor_timestamps_s, absl::Span<const float>(filtered),
                            s.num_joints(), times, offset_s, no_filter, threads);
  if (!r.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("session ", s.id, ": ", r.status().message()));
  }
  for (size_t k = 0; k < spec.sensors.size(); ++k) {
    const int c = ColumnOf(s.joints, spec.sensors[k].joint);
    if (c < 0) continue;
    for (size_t i = 0; i < times.size(); ++i) {
      if (r->in_span[i])
        out(static_cast<Eigen::Index>(k), static_cast<Eigen::Index>(i)) = r->Value(i, c);
    }
  }
  return out;
}

// How far only the site priors fix each joint's zero (docs/design.md, the gauge).
// Two motions leave every marker fit unchanged in every frame:
//  - offset joint k by d and rotate the sites on k's own body by -d about
//    k's axis: exact only when every marker k moves sits on that body (a
//    site further down would need a compensation that depends on the joints
//    in between, which move, so the data break the mode);
//  - for a joint whose axis is fixed in the root body (no sensor joint above
//    it): rotate the mocap transform by d about the axis, offset k by d and
//    rotate every other site by d, exact when all those sites are on bodies
//    no joint moves.
// Each costs S d^2 in the priors, S = sum over the sites it moves of
// |axis x (site - anchor)|^2 / sigma^2 (pose-independent for the sites it
// moves); the cheaper mix of the two leaves variance 1/S_1 + 1/S_2. A joint
// with neither mode has its zero fixed by the data: 0 is returned for it.
struct ZeroSigma {
  double sigma_rad = 0;
  std::vector<std::string> markers;  // whose priors set it (the weaker mode's)
};

std::vector<ZeroSigma> ZeroSigmas(const HandKinematics& kin, const SitePriors& priors) {
  const ComposedModel& composed = kin.composed();
  const mjModel& m = composed.model.mj();
  const int n = kin.num_joints();
  std::vector<ZeroSigma> out(n);
  absl::StatusOr<MjDataPtr> data = composed.model.MakeData();
  if (!data.ok()) return out;
  Eigen::VectorXd q(n);
  for (int k = 0; k < n; ++k) {
    q[k] = std::isfinite(kin.lower(k)) && std::isfinite(kin.upper(k))
               ? 0.5 * (kin.lower(k) + kin.upper(k))
               : 0.0;
  }
  composed.SetPose(q, data->get());
  std::vector<Eigen::Vector3d> x;
  for (int i = 0; i < kin.num_markers(); ++i) {
    x.push_back(HandKinematics::Point(**data, kin.marker_body(i), priors.measured[i]));
  }
  for (int k = 0; k < n; ++k) {
    const int jid = composed.sensor_joint_ids[k];
    const Eigen::Map<const Eigen::Vector3d> axis((*data)->xaxis + 3 * jid);
    const Eigen::Map<const Eigen::Vector3d> anchor((*data)->xanchor + 3 * jid);
    const std::vector<int>& distal = kin.joint_markers(k);
    std::vector<uint8_t> is_distal(kin.num_markers(), 0);
    for (int i : distal) is_distal[i] = 1;
    const int child = m.jnt_bodyid[jid];
    bool own_body_mode = !distal.empty();
    for (int i : distal) own_body_mode &= kin.marker_body(i) == child;
    bool root_mode = kin.BodyJoints(m.body_parentid[child]).empty();
    double s_own = 0, s_root = 0;
    for (int i = 0; i < kin.num_markers(); ++i) {
      const double lever2 = axis.cross(x[i] - anchor).squaredNorm();
      const double w = lever2 / (priors.sigma_m[i] * priors.sigma_m[i]);
      if (is_distal[i]) {
        s_own += w;
      } else {
        s_root += w;
        root_mode &= kin.marker_joints(i).empty();
      }
    }
    double variance = 0;
    if (own_body_mode) variance += 1.0 / s_own;
    if (root_mode) variance += 1.0 / s_root;
    out[k].sigma_rad = std::sqrt(variance);
    const bool own_weaker = own_body_mode && (!root_mode || s_own < s_root);
    for (int i = 0; i < kin.num_markers(); ++i) {
      if ((own_weaker && is_distal[i]) || (!own_weaker && root_mode && !is_distal[i])) {
        out[k].markers.push_back(composed.spec.markers[i].id);
      }
    }
  }
  return out;
}

}  // namespace

// 1-2. Tracking inputs: marker columns and initial angles from the manual
// tables at the known offset (or 0: the angles only seed the solves).
absl::Status CalibrationRun::TimeAlignment() {
  const double seed_offset_s = options.clock_offset_s.value_or(0.0);
  // Each session's sensor stream is median-filtered once (align/resample.h:
  // it removes single-sample spikes); every later read uses the result.
  // Kept as float: medians of ADC counts are counts, which float holds
  // exactly, at half the size of a session-long stream.
  for (const SessionData* s : tracking) {
    filtered.emplace_back();
    if (s->num_joints() > 0) {
      const std::vector<double> median =
          align::MedianPrefilter(s->raw, s->num_joints(), options.median_window, options.threads);
      filtered.back().assign(median.begin(), median.end());
    }
  }
  for (const SessionData* s : tracking) {
    TrackingInput in;
    in.session = s;
    for (const MarkerSpec& m : spec.markers)
      in.marker_columns.push_back(ColumnOf(s->marker_ids, m.id));
    for (const std::string& id : s->marker_ids) {
      if (spec.MarkerIndex(id) < 0) {
        result.warnings.push_back(absl::StrFormat(
            "session %s: marker \"%s\" is not in the robot config and was ignored", s->id, id));
      }
    }
    absl::StatusOr<Eigen::MatrixXd> raw =
        ResampledRaw(*s, filtered[inputs.size()], spec, seed_offset_s, {}, options.threads);
    if (!raw.ok()) return raw.status();
    in.initial_angles_rad = *std::move(raw);  // converted in place
    // Fixed blocks of frames (each value on its own: any thread count gives
    // the same angles).
    constexpr int64_t kFramesPerChunk = 8192;
    const int64_t frames = s->num_frames();
    ParallelFor(options.threads, NumChunks(frames, kFramesPerChunk),
                [&](int, int64_t chunk) {
                  const int64_t end = std::min(frames, (chunk + 1) * kFramesPerChunk);
                  for (int64_t f = chunk * kFramesPerChunk; f < end; ++f) {
                    for (int k = 0; k < n; ++k) {
                      double& v = in.initial_angles_rad(k, f);
                      if (std::isfinite(v)) v = manual[k].AngleRadFromRaw(v);
                    }
                  }
                });
    inputs.push_back(std::move(in));
  }
  for (const MarkerSpec& m : spec.markers) {
    priors.measured.push_back(m.position_m);
    priors.sigma_m.push_back(std::max(m.position_sigma_m, kMinSiteSigmaM));
  }
  return absl::OkStatus();
}

// 3. Sites, transform and per-frame angles.
absl::Status CalibrationRun::Alignment() {
  absl::StatusOr<TrackingResult> solved =
      SolveTracking(*kin, inputs, priors, options.tracking, progress, options.threads);
  if (!solved.ok()) return solved.status();
  tracked.emplace(*std::move(solved));
  // Every later stage (refinement, loop closure, the loop test) computes
  // with the hand as identified.
  if (tracked->kinematics.has_value()) {
    absl::StatusOr<HandKinematics> corrected = HandKinematics::Create(*tracked->kinematics->corrected);
    if (!corrected.ok()) return corrected.status();
    kin.emplace(*std::move(corrected));
  }
  if (!tracked->converged) {
    result.warnings.push_back(absl::StrFormat(
        "not_converged: alignment stopped at its cap of %d iterations "
        "(tracking.max_alternation_rounds) before its tolerance; sites and transform may be off",
        options.tracking.max_alternation_rounds));
  }
  if (std::optional<std::string> w = ModelMismatchWarning(*tracked, composed, priors,
                                                         options.tracking.identification)) {
    result.warnings.push_back(*std::move(w));
  }
  result.rotation = tracked->state.rotation;
  result.translation_m = tracked->state.translation_m;
  result.sites = tracked->state.sites;
  for (int m = 0; m < markers; ++m) {
    result.site_shift_m.push_back((result.sites[m] - priors.measured[m]).norm());
    if (tracked->markers[m].visible_samples == 0) {
      result.warnings.push_back(absl::StrFormat(
          "marker %s was never visible in the tracking sessions: its site stays at the measured "
          "position and the joints it alone observes are unobserved",
          spec.markers[m].id));
    }
  }
  result.markers = tracked->markers;
  result.residual_rms_m = tracked->residual_rms_m;
  return absl::OkStatus();
}

// 4. Clock offset: marker angles (valid frames) against the manual
// calibration of the sensor stream, on the first tracking session.
absl::Status CalibrationRun::ClockOffset() {
  if (options.clock_offset_s.has_value()) {
    result.clock_offset_s = *options.clock_offset_s;
  } else {
    const SessionData& s = *tracking.front();
    const TrackedSession& t = tracked->sessions.front();
    std::vector<double> times(t.frames.size());
    Eigen::MatrixXd marker_angles(n, static_cast<Eigen::Index>(t.frames.size()));
    for (size_t i = 0; i < t.frames.size(); ++i) {
      times[i] = s.mocap_timestamps_s[t.frames[i]];
      for (int k = 0; k < n; ++k) {
        marker_angles(k, static_cast<Eigen::Index>(i)) =
            t.valid(i, k) ? t.angles_rad(k, static_cast<Eigen::Index>(i))
                          : std::numeric_limits<double>::quiet_NaN();
      }
    }
    // As float: this third session-long copy of the sensor stream (raw,
    // filtered, angles) is the job's peak memory.
    std::vector<float> sensor_angles(static_cast<size_t>(s.num_samples()) * n, 0.0F);
    for (int k = 0; k < n; ++k) {
      const int c = ColumnOf(s.joints, spec.sensors[k].joint);
      if (c < 0) {
        marker_angles.row(k).setConstant(std::numeric_limits<double>::quiet_NaN());
        continue;
      }
      // The manual table is monotonic, so the angles of the median-filtered
      // raw values are the median-filtered angles.
      for (int64_t i = 0; i < s.num_samples(); ++i) {
        sensor_angles[i * n + k] = static_cast<float>(manual[k].AngleRadFromRaw(
            filtered.front()[static_cast<size_t>(i) * s.num_joints() + c]));
      }
    }
    align::ClockOffsetOptions clock_options = options.clock;
    clock_options.median_window = 1;
    clock_options.joint_names.clear();
    for (const auto& sensor : spec.sensors) clock_options.joint_names.push_back(sensor.joint);
    absl::StatusOr<align::ClockOffsetEstimate> e = align::EstimateClockOffset(
        times, marker_angles, s.sensor_timestamps_s, sensor_angles, clock_options, options.threads);
    if (!e.ok()) {
      return absl::FailedPreconditionError(absl::StrCat(
          "the clock offset between the sensor and mocap streams could not be estimated (",
          e.status().message(), "); if the offset is known, give it instead of estimating it"));
    }
    result.clock_offset_s = e->offset_s;
    result.clock_offset_estimated = true;
    result.clock_estimate = *e;
  }
  return absl::OkStatus();
}

// 5. Sensor fits from (raw at the offset, marker angle) pairs.
absl::Status CalibrationRun::SensorFit() {
  raw_pairs.assign(n, {});
  angle_pairs.assign(n, {});
  sigma_pairs.assign(n, {});
  std::vector<int64_t> raw_total(n, 0), raw_outside(n, 0);
  std::vector<bool> has_stream(n, false);
  for (size_t si = 0; si < tracking.size(); ++si) {
    const SessionData& s = *tracking[si];
    const TrackedSession& t = tracked->sessions[si];
    absl::StatusOr<Eigen::MatrixXd> raw =
        ResampledRaw(s, filtered[si], spec, result.clock_offset_s, t.frames);
    if (!raw.ok()) return raw.status();
    fit_raw_by_session.push_back(*raw);
    for (int k = 0; k < n; ++k) {
      has_stream[k] = has_stream[k] || ColumnOf(s.joints, spec.sensors[k].joint) >= 0;
      const fit::PiecewiseLinearCalibration& table = manual[k].table();
      for (size_t i = 0; i < t.frames.size(); ++i) {
        const double r = (*raw)(k, static_cast<Eigen::Index>(i));
        if (!std::isfinite(r)) continue;
        ++raw_total[k];
        if (r < table.raw_min() || r > table.raw_max()) ++raw_outside[k];
        if (!t.valid(i, k)) continue;
        raw_pairs[k].push_back(r);
        angle_pairs[k].push_back(t.angles_rad(k, static_cast<Eigen::Index>(i)));
        sigma_pairs[k].push_back(t.sigma_rad(k, static_cast<Eigen::Index>(i)));
      }
    }
  }
  result.calibration = manual;
  result.joints.assign(n, {});
  std::vector<ZeroSigma> zero_sigma = ZeroSigmas(*kin, priors);
  // With identification, the zero's uncertainty from everything the
  // alignment estimated, the model tolerance included, when it is larger.
  std::vector<uint8_t> zero_from_model(n, 0);
  if (tracked->kinematics.has_value()) {
    for (int k = 0; k < n; ++k) {
      const double s = tracked->kinematics->zero_sigma_rad[k];
      if (s > zero_sigma[k].sigma_rad) zero_sigma[k].sigma_rad = s, zero_from_model[k] = 1;
    }
  }
  std::vector<std::string> weak_model_zeros;
  for (int k = 0; k < n; ++k) {
    if (zero_from_model[k] && zero_sigma[k].sigma_rad / kDeg > options.max_zero_sigma_deg) {
      weak_model_zeros.push_back(
          absl::StrFormat("%s %.2f", spec.sensors[k].joint, zero_sigma[k].sigma_rad / kDeg));
    }
  }
  if (!weak_model_zeros.empty()) {
    const ModelTolerance tolerance = EffectiveTolerance(spec, options.tracking.model_tolerance);
    result.warnings.push_back(absl::StrFormat(
        "weak_zero: with the kinematics identified, the markers cannot tell these joints' zeros "
        "from link positions or axes within the model tolerance (%.2f mm, %.2f deg), 1 sigma in "
        "deg: %s; tighten the robot config's model_tolerance if the links are known better, or "
        "check these zeros on the jig",
        1e3 * tolerance.axis_position_sigma_m, tolerance.axis_tilt_sigma_rad / kDeg,
        absl::StrJoin(weak_model_zeros, ", ")));
  }
  zero_gauge_sigma_rad.clear();
  for (const ZeroSigma& z : zero_sigma) zero_gauge_sigma_rad.push_back(z.sigma_rad);
  // The joints' fits are independent: in parallel, one joint per chunk.
  std::atomic<int> fits_done{0};
  std::atomic<bool> cancelled{false};
  ParallelFor(options.threads, n, [&](int worker, int64_t chunk) {
    const int k = static_cast<int>(chunk);
    if (cancelled.load()) return;
    if (worker == 0 && !Report(Stage::kSensorFit, static_cast<double>(fits_done.load()) / n)) {
      cancelled = true;
      return;
    }
    JointResult& j = result.joints[k];
    j.joint = spec.sensors[k].joint;
    j.kind = spec.sensors[k].kind;
    j.zero_sigma_deg = j.zero_gauge_sigma_deg = zero_sigma[k].sigma_rad / kDeg;
    if (j.zero_gauge_sigma_deg > options.max_zero_sigma_deg && !zero_from_model[k]) {
      j.warnings.push_back(absl::StrFormat(
          "weak_zero: markers cannot tell this joint's zero from a shift of their sites, and "
          "the priors of %s fix it only to %.2f deg (1 sigma); measure those more precisely",
          absl::StrJoin(zero_sigma[k].markers, ", "), j.zero_gauge_sigma_deg));
    }
    j.raw_outside_table_fraction =
        raw_total[k] > 0 ? static_cast<double>(raw_outside[k]) / raw_total[k] : 0;
    if (j.raw_outside_table_fraction > options.raw_outside_table_warning_fraction) {
      j.warnings.push_back(absl::StrFormat(
          "raw_outside_table: %.1f%% of the raw values lie outside the manual table's %g..%g",
          100 * j.raw_outside_table_fraction, manual[k].table().raw_min(),
          manual[k].table().raw_max()));
    }
    if (!has_stream[k]) {
      j.status = JointStatus::kNoSensorStream;
      j.message = "no tracking session has a sensor stream for this joint";
    } else if (raw_pairs[k].empty()) {
      j.status = JointStatus::kUnobserved;
      j.message = "no frame gave a valid marker angle (markers distal to it never seen well)";
    } else {
      // The plot's data points: an even subset in time order.
      const size_t pairs = raw_pairs[k].size();
      const size_t plot_count = std::min(pairs, static_cast<size_t>(options.max_plot_samples));
      for (size_t p = 0; p < plot_count; ++p) {
        const size_t i = p * pairs / plot_count;
        j.fit_samples.push_back({raw_pairs[k][i], angle_pairs[k][i] / kDeg});
      }
      j.median_angle_sigma_deg = Median(sigma_pairs[k]) / kDeg;
      fit::SensorFitOptions fo = options.sensor_fit;
      fo.loss_scale_deg = std::max(fo.loss_scale_deg, 1.5 * j.median_angle_sigma_deg);
      fo.outlier_threshold_deg = std::max(fo.outlier_threshold_deg, 5 * j.median_angle_sigma_deg);
      const fit::FitJointRange range{kin->lower(k), kin->upper(k)};
      // An even subset in time order when there are more pairs than needed:
      // the fits' error is bias (model family, angle estimates), not noise.
      std::vector<double> fit_raw, fit_angle;
      const size_t count = raw_pairs[k].size();
      const size_t step =
          (count + options.max_fit_samples - 1) / static_cast<size_t>(options.max_fit_samples);
      for (size_t i = 0; i < count; i += std::max<size_t>(step, 1)) {
        fit_raw.push_back(raw_pairs[k][i]);
        fit_angle.push_back(angle_pairs[k][i]);
      }
      const auto fit_start = std::chrono::steady_clock::now();
      absl::StatusOr<fit::SensorFit> f =
          fit::FitSensor(j.kind, fit_raw, fit_angle, range, fo, &manual[k].table());
      j.fit_seconds =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - fit_start).count();
      if (f.ok()) j.fit_iterations = f->iterations;
      if (!f.ok()) {
        j.status = JointStatus::kFitFailed;
        j.message = std::string(f.status().message());
      } else {
        j.fitted = true;
        j.residual_rms_deg = f->residual_rms_deg;
        j.num_samples = f->num_samples;
        j.covered_range_fraction = f->covered_range_fraction;
        j.raw_min = f->raw_min;
        j.raw_max = f->raw_max;
        for (const std::string& w : f->warnings) j.warnings.push_back(w);
        result.calibration[k] = JointCalibration::Fitted(*std::move(f));
      }
    }
    ++fits_done;
  });
  if (cancelled.load()) return StageCancelled(Stage::kSensorFit);
  for (const JointResult& j : result.joints) {
    if (j.status != JointStatus::kOk) {
      result.warnings.push_back(absl::StrFormat("joint %s keeps its manual calibration: %s (%s)",
                                                j.joint, JointStatusName(j.status), j.message));
    }
  }
  return absl::OkStatus();
}

}  // namespace calib::pipeline
