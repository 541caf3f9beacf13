#include "server/calibration_runner.h"

#include <algorithm>
#include <cmath>
#include <exception>
#include <utility>

#include "absl/container/flat_hash_map.h"
#include "absl/container/flat_hash_set.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "calib/internal/batch_summary.pb.h"
#include "calib/model.h"
#include "calib/robot_spec_proto.h"
#include "server/model_snapshot.h"
#include "server/resource_names.h"

namespace calib::server {
namespace {

// Share of the whole job done when each stage ends, in stage.h's order
// (engine_bench --seed 7 stage times, with loading taken as 5%: alignment
// and poses dominate).
constexpr double kStageEnd[pipeline::kNumStages] = {
    0.0,   // queued
    0.05,  // loading
    0.17,  // time_alignment
    0.57,  // alignment
    0.61,  // poses
    0.72,  // clock_offset
    0.83,  // sensor_fit
    0.95,  // refinement
    0.96,  // loop_closure
    0.98,  // uncertainty
    0.99,  // validation
    1.0,   // done
};

double StageEnd(pipeline::Stage stage) { return kStageEnd[static_cast<int>(stage)]; }

double StageStart(pipeline::Stage stage) {
  const int i = static_cast<int>(stage);
  return i == 0 ? 0.0 : kStageEnd[i - 1];
}

}  // namespace

absl::StatusOr<ComposedModel> ComposeRobot(storage::Database& db, const v1::Robot& robot,
                                           const std::string& models_dir,
                                           const v1::CalibrationOptions* options) {
  absl::StatusOr<RobotSpec> spec = RobotSpecFromProto(robot.config());
  if (!spec.ok()) return spec.status();
  if (options != nullptr) {
    if (absl::Status s = CheckSensorKindOverrides(*options, robot.config()); !s.ok()) return s;
    for (const auto& [joint, kind] : options->sensor_kind_overrides()) {
      spec->sensors[spec->SensorIndex(joint)].kind =
          kind == v1::HALL ? SensorKind::kHall : SensorKind::kPotentiometer;
    }
  }
  if (robot.model_case() == v1::Robot::MODEL_NOT_SET) {
    return absl::FailedPreconditionError(absl::StrCat(robot.name(), ": the robot has no model"));
  }
  absl::StatusOr<ModelBundle> bundle = LoadRobotModel(db, robot, models_dir);
  if (!bundle.ok()) return bundle.status();
  return ComposeModelBundle(*bundle, *spec, {.source_name = robot.name()});
}

pipeline::SessionWindowOptions JobSessionWindows(const v1::CalibrationOptions& options) {
  pipeline::SessionWindowOptions w;
  w.max_frames = pipeline::TrackingOptions().max_fit_frames_per_session;
  if (options.has_clock_offset_s()) {
    w.min_offset_s = w.max_offset_s = options.clock_offset_s();
  } else {
    const align::ClockOffsetOptions search;  // the engine's (CalibrationOptions::clock)
    w.min_offset_s = search.search_min_s;
    w.max_offset_s = search.search_max_s;
  }
  return w;
}

absl::StatusOr<pipeline::SessionData> LoadSessionData(
    storage::Database& db, const std::string& robot_id, const std::string& session_id,
    const pipeline::SessionWindowOptions& window_options) {
  if (absl::Status s = window_options.Validate(); !s.ok()) return s;
  absl::StatusOr<storage::SessionRow> row = db.GetSession(robot_id, session_id);
  if (!row.ok()) return row.status();
  v1::Session meta;
  if (!meta.ParseFromString(row->body)) {
    return absl::InternalError(absl::StrCat("session ", session_id, ": stored record is corrupt"));
  }
  // The mocap span and frame count from the batch summaries (small), so
  // that the windows and the frame stride are known before the first frame
  // is stored. Without summaries (none carries mocap frames) the session is
  // loaded whole. The frame stride is for TRACKING sessions only (the
  // tracking solve's budget); loop sessions keep their windows' frames.
  pipeline::SessionWindows windows;
  if (window_options.max_kept_s > 0 || window_options.max_frames > 0) {
    absl::StatusOr<std::vector<std::string>> summaries = db.BatchSummaries(robot_id, session_id);
    if (!summaries.ok()) return summaries.status();
    double first_s = 0, last_s = 0;
    int64_t frames = 0;
    for (size_t i = 0; i < summaries->size(); ++i) {
      internal::BatchSummary summary;
      if (!summary.ParseFromString((*summaries)[i])) {
        return absl::InternalError(
            absl::StrFormat("session %s: stored summary of batch %d does not parse", session_id, i));
      }
      if (summary.mocap_frames() == 0) continue;
      if (frames == 0) first_s = summary.mocap_first_s();
      last_s = std::max(last_s, summary.mocap_last_s());
      frames += summary.mocap_frames();
    }
    if (frames > 0) {
      pipeline::SessionWindowOptions o = window_options;
      if (meta.kind() != v1::Session::TRACKING) o.max_frames = 0;
      windows = pipeline::SessionWindows::Plan(first_s, last_s, o, frames);
    }
  }
  pipeline::SessionData out;
  out.id = SessionResourceName(robot_id, session_id);
  out.kind = meta.kind() == v1::Session::LOOP_CLOSURE ? pipeline::SessionKind::kLoopClosure
                                                      : pipeline::SessionKind::kTracking;
  out.loop_fingertips.assign(meta.loop_fingertips().begin(), meta.loop_fingertips().end());

  // Columns are unified across batches: a marker or joint first seen in a
  // later batch widens the layout (earlier frames: not visible / no value).
  absl::flat_hash_map<std::string, int> marker_col, joint_col;
  auto widen_markers = [&](const std::string& id) {
    const int old_width = out.num_markers();
    out.marker_ids.push_back(id);
    marker_col[id] = old_width;
    const size_t frames = out.mocap_timestamps_s.size();
    std::vector<float> pos(frames * (old_width + 1) * 3, 0.0f);
    std::vector<uint8_t> vis(frames * (old_width + 1), 0);
    for (size_t f = 0; f < frames; ++f) {
      for (int m = 0; m < old_width; ++m) {
        vis[f * (old_width + 1) + m] = out.visible[f * old_width + m];
        for (int a = 0; a < 3; ++a) {
          pos[(f * (old_width + 1) + m) * 3 + a] = out.positions_m[(f * old_width + m) * 3 + a];
        }
      }
    }
    out.positions_m.swap(pos);
    out.visible.swap(vis);
  };
  auto widen_joints = [&](const std::string& joint) {
    const int old_width = out.num_joints();
    out.joints.push_back(joint);
    joint_col[joint] = old_width;
    const size_t samples = out.sensor_timestamps_s.size();
    std::vector<double> raw(samples * (old_width + 1), std::nan(""));
    for (size_t i = 0; i < samples; ++i) {
      for (int j = 0; j < old_width; ++j) raw[i * (old_width + 1) + j] = out.raw[i * old_width + j];
    }
    out.raw.swap(raw);
  };
  absl::Status parse_error;
  absl::Status read = db.ReadBatches(robot_id, session_id, 0, [&](storage::BatchRow& b) {
    v1::SampleBatch batch;
    if (!batch.ParseFromString(b.payload)) {
      parse_error = absl::InternalError(
          absl::StrFormat("session %s: stored batch %d does not parse", session_id, b.seq));
      return false;
    }
    const v1::MocapBlock& mocap = batch.mocap();
    std::vector<int> cols;
    for (const std::string& id : mocap.marker_ids()) {
      if (!marker_col.contains(id)) widen_markers(id);
      cols.push_back(marker_col[id]);
    }
    const int width = out.num_markers();
    const int block = mocap.marker_ids_size();
    for (int f = 0; f < mocap.timestamps_s_size(); ++f) {
      if (!windows.KeepNextFrame(mocap.timestamps_s(f))) continue;
      out.mocap_timestamps_s.push_back(mocap.timestamps_s(f));
      out.positions_m.resize(out.positions_m.size() + 3 * width, 0.0f);
      out.visible.resize(out.visible.size() + width, 0);
      const size_t base = out.visible.size() - width;
      for (int c = 0; c < block; ++c) {
        const int i = f * block + c;
        out.visible[base + cols[c]] = mocap.visible(i) ? 1 : 0;
        for (int a = 0; a < 3; ++a)
          out.positions_m[3 * (base + cols[c]) + a] = mocap.positions_m(3 * i + a);
      }
    }
    const v1::SensorBlock& sensors = batch.sensors();
    std::vector<int> jcols;
    for (const std::string& j : sensors.joints()) {
      if (!joint_col.contains(j)) widen_joints(j);
      jcols.push_back(joint_col[j]);
    }
    const int jwidth = out.num_joints();
    const int jblock = sensors.joints_size();
    for (int i = 0; i < sensors.timestamps_s_size(); ++i) {
      if (!windows.KeepSample(sensors.timestamps_s(i))) continue;
      out.sensor_timestamps_s.push_back(sensors.timestamps_s(i));
      out.raw.resize(out.raw.size() + jwidth, std::nan(""));
      const size_t base = out.raw.size() - jwidth;
      for (int c = 0; c < jblock; ++c) out.raw[base + jcols[c]] = sensors.raw(i * jblock + c);
    }
    return true;
  });
  if (!read.ok()) return read;
  if (!parse_error.ok()) return parse_error;
  // A joint missing from some batches would leave NaN raw values: the
  // engine needs every stream complete, so such a joint is dropped.
  for (int j = out.num_joints() - 1; j >= 0; --j) {
    bool complete = true;
    for (size_t i = 0; i < out.sensor_timestamps_s.size() && complete; ++i) {
      complete = std::isfinite(out.raw[i * out.num_joints() + j]);
    }
    if (complete) continue;
    const int w = out.num_joints();
    std::vector<double> raw;
    raw.reserve(out.sensor_timestamps_s.size() * (w - 1));
    for (size_t i = 0; i < out.sensor_timestamps_s.size(); ++i) {
      for (int c = 0; c < w; ++c) {
        if (c != j) raw.push_back(out.raw[i * w + c]);
      }
    }
    out.raw.swap(raw);
    out.joints.erase(out.joints.begin() + j);
  }
  return out;
}

absl::Status CheckCalibrationRequest(storage::Database& db, const std::string& robot_id,
                                     const v1::Robot& robot, const v1::Calibration& calibration) {
  if (calibration.sessions().empty()) {
    return absl::InvalidArgumentError(
        "calibration.sessions: name at least one TRACKING session (robots/{robot}/sessions/{id})");
  }
  absl::flat_hash_set<std::string> seen;
  int tracking = 0;
  for (int i = 0; i < calibration.sessions_size(); ++i) {
    const std::string field = absl::StrFormat("calibration.sessions[%d]", i);
    absl::StatusOr<SessionName> name = ParseSessionName(calibration.sessions(i), field);
    if (!name.ok()) return name.status();
    if (name->robot_id != robot_id) {
      return absl::InvalidArgumentError(
          absl::StrFormat("%s: session \"%s\" belongs to robot %s, not %s", field,
                          calibration.sessions(i), name->robot_id, robot_id));
    }
    if (!seen.insert(name->session_id).second) {
      return absl::InvalidArgumentError(
          absl::StrFormat("%s: session \"%s\" is named twice", field, calibration.sessions(i)));
    }
    absl::StatusOr<storage::SessionRow> row = db.GetSession(robot_id, name->session_id);
    if (!row.ok()) return row.status();
    if (row->state != storage::SessionState::kSealed) {
      return absl::FailedPreconditionError(absl::StrFormat(
          "%s: session %s is still OPEN; seal it (SealSession) before calibrating, so the data "
          "cannot change under the job",
          field, calibration.sessions(i)));
    }
    v1::Session meta;
    if (!meta.ParseFromString(row->body)) {
      return absl::InternalError(absl::StrCat(field, ": stored session record is corrupt"));
    }
    tracking += meta.kind() == v1::Session::TRACKING ? 1 : 0;
  }
  if (tracking == 0) {
    return absl::FailedPreconditionError(
        "calibration.sessions: none is a TRACKING session; a calibration needs at least one");
  }
  const v1::CalibrationOptions& o = calibration.options();
  if (o.max_iterations() < 0 || o.max_iterations() > 1000) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "calibration.options.max_iterations = %d: must be in [0, 1000]", o.max_iterations()));
  }
  if (!(o.tolerance() >= 0) || !(o.tolerance() < 1)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("calibration.options.tolerance = %g: must be in [0, 1)", o.tolerance()));
  }
  if (o.has_clock_offset_s() && !(std::abs(o.clock_offset_s()) <= 10)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("calibration.options.clock_offset_s = %g: must be finite and within 10 s",
                        o.clock_offset_s()));
  }
  absl::flat_hash_set<std::string> joints;
  for (const v1::JointSensor& s : robot.config().sensors()) joints.insert(s.joint());
  for (int i = 0; i < o.joints_size(); ++i) {
    if (!joints.contains(o.joints(i))) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "calibration.options.joints[%d]: no sensor joint %s in the robot", i,
          QuoteForError(o.joints(i))));
    }
  }
  return CheckSensorKindOverrides(o, robot.config());
}

absl::Status CheckSensorKindOverrides(const v1::CalibrationOptions& options,
                                      const v1::RobotConfig& config) {
  for (const auto& [joint, kind] : options.sensor_kind_overrides()) {
    bool known = false;
    for (const v1::JointSensor& s : config.sensors()) known |= s.joint() == joint;
    if (!known) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "calibration.options.sensor_kind_overrides: no sensor joint %s in the robot",
          QuoteForError(joint)));
    }
    if (kind != v1::POTENTIOMETER && kind != v1::HALL) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "calibration.options.sensor_kind_overrides[%s]: must be POTENTIOMETER or HALL", joint));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<v1::CalibrationResult> RunCalibrationJob(storage::Database& db,
                                                        const std::string& models_dir,
                                                        const storage::CalibrationRow& row,
                                                        const JobProgressFn& progress,
                                                        ThreadBudget* threads) {
  v1::Calibration calibration;
  if (!calibration.ParseFromString(row.body)) {
    return absl::InternalError("stored calibration record is corrupt");
  }
  absl::StatusOr<storage::RobotRow> robot_row = db.GetRobot(row.robot_id);
  if (!robot_row.ok()) return robot_row.status();
  v1::Robot robot;
  if (!robot.ParseFromString(robot_row->body)) {
    return absl::InternalError("stored robot record is corrupt");
  }
  if (!progress(pipeline::Stage::kLoading, 0)) {
    return absl::CancelledError("calibration cancelled while loading");
  }
  absl::StatusOr<ComposedModel> composed =
      ComposeRobot(db, robot, models_dir, &calibration.options());
  if (!composed.ok()) return composed.status();

  // Sessions, in the order named.
  std::vector<pipeline::SessionData> sessions;
  std::vector<std::string> tracking_names;
  for (int i = 0; i < calibration.sessions_size(); ++i) {
    absl::StatusOr<SessionName> name = ParseSessionName(calibration.sessions(i), "sessions");
    if (!name.ok()) return name.status();
    absl::StatusOr<pipeline::SessionData> s = LoadSessionData(
        db, row.robot_id, name->session_id, JobSessionWindows(calibration.options()));
    if (!s.ok()) return s.status();
    if (s->kind == pipeline::SessionKind::kTracking)
      tracking_names.push_back(calibration.sessions(i));
    sessions.push_back(*std::move(s));
    if (!progress(pipeline::Stage::kLoading,
                  StageEnd(pipeline::Stage::kLoading) * (i + 1) / calibration.sessions_size())) {
      return absl::CancelledError("calibration cancelled while loading");
    }
  }

  // Engine options from the request.
  pipeline::CalibrationOptions options;
  const v1::CalibrationOptions& o = calibration.options();
  if (o.has_clock_offset_s()) options.clock_offset_s = o.clock_offset_s();
  if (o.max_iterations() > 0) options.tracking.max_alternation_rounds = o.max_iterations();
  if (o.tolerance() > 0) options.tracking.alternation_tolerance = o.tolerance();
  options.use_loop_closure = !o.skip_loop_closure();
  options.threads = threads;

  // The engine reports its own stages; map them onto the job's fraction.
  const pipeline::ProgressFn engine_progress = [&](pipeline::Stage stage, double fraction) {
    const double start = StageStart(stage), end = StageEnd(stage);
    return progress(stage, start + (end - start) * std::clamp(fraction, 0.0, 1.0));
  };
  absl::StatusOr<pipeline::CalibrationResult> result;
  try {
    result = pipeline::Calibrate(*composed, sessions, options, engine_progress);
  } catch (const std::exception& e) {
    // The engine does not throw; if a library underneath ever does, the job
    // fails instead of the server.
    return absl::InternalError(absl::StrCat("calibration engine failed: ", e.what()));
  }
  if (!result.ok()) return result.status();

  // Joints not asked for keep their manual calibration.
  if (!o.joints().empty()) {
    absl::flat_hash_set<std::string> wanted(o.joints().begin(), o.joints().end());
    absl::StatusOr<std::vector<pipeline::JointCalibration>> manual =
        pipeline::ManualCalibrations(composed->spec);
    if (!manual.ok()) return manual.status();
    for (size_t k = 0; k < result->joints.size(); ++k) {
      pipeline::JointResult& j = result->joints[k];
      if (wanted.contains(j.joint)) continue;
      result->calibration[k] = (*manual)[k];
      j.status = pipeline::JointStatus::kNotRequested;
      j.message = "not among calibration.options.joints";
      j.fitted = false;
    }
  }
  std::vector<const pipeline::SessionData*> tracking;
  for (const pipeline::SessionData& s : sessions) {
    if (s.kind == pipeline::SessionKind::kTracking) tracking.push_back(&s);
  }
  v1::CalibrationResult proto = ResultToProto(*result, *composed, tracking_names, tracking);
  proto.set_name(CalibrationResourceName(row.robot_id, row.id));
  return proto;
}

v1::CalibrationSummary SummarizeResult(const v1::CalibrationResult& result) {
  v1::CalibrationSummary s;
  for (const v1::JointResult& j : result.joints()) {
    if (j.joint_status() == v1::JOINT_OK) {
      s.set_joints_calibrated(s.joints_calibrated() + 1);
    } else {
      s.set_joints_kept_manual(s.joints_kept_manual() + 1);
    }
  }
  s.set_residual_rms_m(result.residual_rms_m());
  s.set_clock_offset_s(result.clock_offset_s());
  double manual = 0, calibrated = 0;
  for (const v1::LoopTestResult& l : result.loop_test()) {
    manual += l.manual().mean_m();
    calibrated += l.calibrated().mean_m();
  }
  if (result.loop_test_size() > 0) {
    s.set_loop_mean_manual_m(manual / result.loop_test_size());
    s.set_loop_mean_new_m(calibrated / result.loop_test_size());
  }
  int warnings = result.warnings_size();
  for (const v1::JointResult& j : result.joints()) warnings += j.warnings_size();
  s.set_warnings(warnings);
  return s;
}

}  // namespace calib::server
