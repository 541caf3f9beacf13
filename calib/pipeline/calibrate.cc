#include "calib/pipeline/calibrate.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "calib/align/resample.h"
#include "calib/pipeline/hand_kinematics.h"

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

class StageClock {
 public:
  explicit StageClock(std::vector<StageTime>* out) : out_(out) {}
  void Next(const std::string& stage) {
    const auto now = std::chrono::steady_clock::now();
    if (!current_.empty()) {
      out_->push_back({current_, std::chrono::duration<double>(now - start_).count()});
    }
    current_ = stage;
    start_ = now;
  }

 private:
  std::vector<StageTime>* out_;
  std::string current_;
  std::chrono::steady_clock::time_point start_;
};

// The session's raw values of every spec joint resampled at its mocap
// timestamps + offset; NaN where the session has no stream for the joint or
// the frame is out of the stream's span.
absl::StatusOr<Eigen::MatrixXd> ResampledRaw(const SessionData& s, const RobotSpec& spec,
                                             double offset_s) {
  Eigen::MatrixXd out =
      Eigen::MatrixXd::Constant(static_cast<Eigen::Index>(spec.sensors.size()), s.num_frames(),
                                std::numeric_limits<double>::quiet_NaN());
  if (s.num_samples() == 0 || s.num_joints() == 0) return out;
  absl::StatusOr<align::ResampledStream> r = align::ResampleStream(
      s.sensor_timestamps_s, s.raw, s.num_joints(), s.mocap_timestamps_s, offset_s);
  if (!r.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("session ", s.id, ": ", r.status().message()));
  }
  for (size_t k = 0; k < spec.sensors.size(); ++k) {
    const int c = ColumnOf(s.joints, spec.sensors[k].joint);
    if (c < 0) continue;
    for (int64_t f = 0; f < s.num_frames(); ++f) {
      if (r->in_span[f]) out(static_cast<Eigen::Index>(k), f) = r->Value(f, c);
    }
  }
  return out;
}

}  // namespace

absl::Status CalibrationOptions::Validate() const {
  if (clock_offset_s.has_value() && !std::isfinite(*clock_offset_s)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("clock_offset_s = %g: must be finite", *clock_offset_s));
  }
  if (loop_test_max_frames < 0) {
    return absl::InvalidArgumentError(
        absl::StrFormat("loop_test_max_frames = %d: must be >= 0", loop_test_max_frames));
  }
  auto prefixed = [](const char* prefix, absl::Status s) {
    return s.ok() ? s : absl::InvalidArgumentError(absl::StrCat(prefix, s.message()));
  };
  if (absl::Status s = prefixed("tracking.", tracking.Validate()); !s.ok()) return s;
  if (absl::Status s = prefixed("clock.", clock.Validate()); !s.ok()) return s;
  if (absl::Status s = prefixed("sensor_fit.", sensor_fit.Validate()); !s.ok()) return s;
  if (absl::Status s = prefixed("loop_closure.", loop_closure.Validate()); !s.ok()) return s;
  return absl::OkStatus();
}

absl::StatusOr<CalibrationResult> Calibrate(const ComposedModel& composed,
                                            const std::vector<SessionData>& sessions,
                                            const CalibrationOptions& options,
                                            const ProgressFn& progress) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  for (const SessionData& s : sessions) {
    if (absl::Status st = s.Validate(); !st.ok()) return st;
  }
  const RobotSpec& spec = composed.spec;
  absl::StatusOr<HandKinematics> kin = HandKinematics::Create(composed);
  if (!kin.ok()) return kin.status();
  absl::StatusOr<std::vector<JointCalibration>> manual = ManualCalibrations(spec);
  if (!manual.ok()) return manual.status();
  const int n = composed.num_sensors();
  const int markers = static_cast<int>(spec.markers.size());

  CalibrationResult result;
  StageClock clock(&result.stage_times);
  clock.Next("time_alignment");

  // 1-2. Tracking inputs: marker columns and initial angles from the manual
  // tables at the known offset (or 0: the angles only seed the solves).
  std::vector<const SessionData*> tracking;
  bool have_loops = false;
  for (const SessionData& s : sessions) {
    if (s.kind == SessionKind::kTracking) tracking.push_back(&s);
    have_loops |= s.kind == SessionKind::kLoopClosure;
  }
  if (tracking.empty()) {
    return absl::FailedPreconditionError("calibration needs at least one TRACKING session");
  }
  const double seed_offset_s = options.clock_offset_s.value_or(0.0);
  std::vector<TrackingInput> inputs;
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
    absl::StatusOr<Eigen::MatrixXd> raw = ResampledRaw(*s, spec, seed_offset_s);
    if (!raw.ok()) return raw.status();
    in.initial_angles_rad = *raw;
    for (int k = 0; k < n; ++k) {
      for (int64_t f = 0; f < s->num_frames(); ++f) {
        const double v = (*raw)(k, f);
        in.initial_angles_rad(k, f) = std::isfinite(v) ? (*manual)[k].AngleRadFromRaw(v) : v;
      }
    }
    inputs.push_back(std::move(in));
  }
  SitePriors priors;
  for (const MarkerSpec& m : spec.markers) {
    priors.measured.push_back(m.position_m);
    priors.sigma_m.push_back(std::max(m.position_sigma_m, kMinSiteSigmaM));
  }

  // 3. Sites, transform and per-frame angles.
  clock.Next("alignment");
  absl::StatusOr<TrackingResult> tracked =
      SolveTracking(*kin, inputs, priors, options.tracking, progress);
  if (!tracked.ok()) return tracked.status();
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

  // 4. Clock offset: marker angles (valid frames) against the manual
  // calibration of the sensor stream, on the first tracking session.
  clock.Next("clock_offset");
  if (progress && !progress("clock_offset", 0)) {
    return absl::CancelledError("calibration cancelled during clock_offset");
  }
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
    std::vector<double> sensor_angles(static_cast<size_t>(s.num_samples()) * n, 0.0);
    for (int k = 0; k < n; ++k) {
      const int c = ColumnOf(s.joints, spec.sensors[k].joint);
      if (c < 0) {
        marker_angles.row(k).setConstant(std::numeric_limits<double>::quiet_NaN());
        continue;
      }
      for (int64_t i = 0; i < s.num_samples(); ++i) {
        sensor_angles[i * n + k] =
            (*manual)[k].AngleRadFromRaw(s.raw[static_cast<size_t>(i) * s.num_joints() + c]);
      }
    }
    absl::StatusOr<align::ClockOffsetEstimate> e = align::EstimateClockOffset(
        times, marker_angles, s.sensor_timestamps_s, sensor_angles, options.clock);
    if (!e.ok()) {
      return absl::FailedPreconditionError(absl::StrCat(
          "the clock offset between the sensor and mocap streams could not be estimated (",
          e.status().message(), "); pass it as clock_offset_s"));
    }
    result.clock_offset_s = e->offset_s;
    result.clock_offset_estimated = true;
    result.clock_estimate = *e;
  }

  // 5. Sensor fits from (raw at the offset, marker angle) pairs.
  clock.Next("sensor_fit");
  std::vector<std::vector<double>> raw_pairs(n), angle_pairs(n), sigma_pairs(n);
  std::vector<int64_t> raw_total(n, 0), raw_outside(n, 0);
  std::vector<bool> has_stream(n, false);
  for (size_t si = 0; si < tracking.size(); ++si) {
    const SessionData& s = *tracking[si];
    const TrackedSession& t = tracked->sessions[si];
    absl::StatusOr<Eigen::MatrixXd> raw = ResampledRaw(s, spec, result.clock_offset_s);
    if (!raw.ok()) return raw.status();
    for (int k = 0; k < n; ++k) {
      has_stream[k] = has_stream[k] || ColumnOf(s.joints, spec.sensors[k].joint) >= 0;
      const fit::PiecewiseLinearCalibration& table = (*manual)[k].table();
      for (size_t i = 0; i < t.frames.size(); ++i) {
        const double r = (*raw)(k, t.frames[i]);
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
  result.calibration = *manual;
  for (int k = 0; k < n; ++k) {
    if (progress && !progress("sensor_fit", static_cast<double>(k) / n)) {
      return absl::CancelledError("calibration cancelled during sensor_fit");
    }
    JointResult j;
    j.joint = spec.sensors[k].joint;
    j.kind = spec.sensors[k].kind;
    j.raw_outside_table_fraction =
        raw_total[k] > 0 ? static_cast<double>(raw_outside[k]) / raw_total[k] : 0;
    if (j.raw_outside_table_fraction > 0.01) {
      j.warnings.push_back(absl::StrFormat(
          "raw_outside_table: %.1f%% of the raw values lie outside the manual table's %g..%g",
          100 * j.raw_outside_table_fraction, (*manual)[k].table().raw_min(),
          (*manual)[k].table().raw_max()));
    }
    if (!has_stream[k]) {
      j.status = "no_sensor_stream";
      j.message = "no tracking session has a sensor stream for this joint";
    } else if (raw_pairs[k].empty()) {
      j.status = "unobserved";
      j.message = "no frame gave a valid marker angle (markers distal to it never seen well)";
    } else {
      j.median_angle_sigma_deg = Median(sigma_pairs[k]) / kDeg;
      fit::SensorFitOptions fo = options.sensor_fit;
      fo.loss_scale_deg = std::max(fo.loss_scale_deg, 1.5 * j.median_angle_sigma_deg);
      fo.outlier_threshold_deg = std::max(fo.outlier_threshold_deg, 5 * j.median_angle_sigma_deg);
      const fit::FitJointRange range{kin->lower(k), kin->upper(k)};
      absl::StatusOr<fit::SensorFit> f =
          fit::FitSensor(j.kind, raw_pairs[k], angle_pairs[k], range, fo, &(*manual)[k].table());
      if (!f.ok()) {
        j.status = "fit_failed";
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
    if (j.status != "ok") {
      result.warnings.push_back(absl::StrFormat("joint %s keeps its manual calibration: %s (%s)",
                                                j.joint, j.status, j.message));
    }
    result.joints.push_back(std::move(j));
  }

  // 6. Loop closure for the thumb base joints.
  clock.Next("loop_closure");
  if (have_loops && options.use_loop_closure) {
    if (progress && !progress("loop_closure", 0)) {
      return absl::CancelledError("calibration cancelled during loop_closure");
    }
    LoopClosureOptions lo = options.loop_closure;
    lo.clock_offset_s = result.clock_offset_s;
    absl::StatusOr<LoopClosureResult> loop =
        FitLoopClosure(*kin, sessions, lo, &result.calibration);
    if (!loop.ok()) {
      result.warnings.push_back(absl::StrCat("loop closure skipped: ", loop.status().message()));
    } else {
      for (const LoopClosureJoint& lj : loop->joints) {
        JointResult& j = result.joints[lj.joint];
        j.loop_corrected = true;
        j.loop_offset_rad = lj.offset_rad;
        j.loop_gain = lj.gain;
      }
      for (const std::string& w : loop->warnings) result.warnings.push_back("loop closure: " + w);
      result.loop_closure = *std::move(loop);
    }
  }

  // Change against the manual curve over each fitted joint's covered range.
  for (int k = 0; k < n; ++k) {
    JointResult& j = result.joints[k];
    if (!j.fitted) continue;
    for (int i = 0; i <= 100; ++i) {
      const double raw = j.raw_min + (j.raw_max - j.raw_min) * i / 100;
      j.max_change_vs_manual_deg = std::max(
          j.max_change_vs_manual_deg,
          std::abs(result.calibration[k].AngleDegFromRaw(raw) - (*manual)[k].AngleDegFromRaw(raw)));
    }
  }

  // 7. The loop test, manual vs new.
  clock.Next("validation");
  LoopTestOptions to;
  to.clock_offset_s = result.clock_offset_s;
  to.max_frames = options.loop_test_max_frames;
  for (const SessionData& s : sessions) {
    if (s.kind != SessionKind::kLoopClosure) continue;
    if (progress && !progress("validation", 0)) {
      return absl::CancelledError("calibration cancelled during validation");
    }
    absl::StatusOr<LoopTestStats> before = RunLoopTest(*kin, s, *manual, to);
    absl::StatusOr<LoopTestStats> after = RunLoopTest(*kin, s, result.calibration, to);
    if (!before.ok() || !after.ok()) {
      result.warnings.push_back(
          absl::StrCat("loop test of session ", s.id,
                       " skipped: ", (before.ok() ? after.status() : before.status()).message()));
      continue;
    }
    result.loop_test.push_back({s.id, *before, *after});
  }
  clock.Next("");
  result.tracking = *std::move(tracked);
  return result;
}

}  // namespace calib::pipeline
