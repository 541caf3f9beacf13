// calib.v1.CalibService's calibration calls (declared in calib_service.h):
// authenticate, validate, talk to storage and the job pool, convert errors
// at the edge. The jobs themselves run in calibration_jobs.cc.
#include <google/protobuf/util/time_util.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <utility>

#include "absl/container/flat_hash_map.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/synchronization/mutex.h"
#include "calib/fit/curve_proto.h"
#include "calib/pipeline/calibrate.h"
#include "calib/pipeline/hand_kinematics.h"
#include "calib/pipeline/joint_calibration.h"
#include "calib/pipeline/loop/loop_test.h"
#include "calib/pipeline/stage_proto.h"
#include "server/auth.h"
#include "server/calib_service.h"
#include "server/calibration_export.h"
#include "server/calibration_jobs.h"
#include "server/calibration_runner.h"
#include "server/model_snapshot.h"
#include "server/status_convert.h"

namespace calib::server {
namespace {

using google::protobuf::util::TimeUtil;

v1::Calibration::State StateToProto(storage::CalibrationState s) {
  switch (s) {
    case storage::CalibrationState::kQueued:
      return v1::Calibration::QUEUED;
    case storage::CalibrationState::kRunning:
      return v1::Calibration::RUNNING;
    case storage::CalibrationState::kSucceeded:
      return v1::Calibration::SUCCEEDED;
    case storage::CalibrationState::kFailed:
      return v1::Calibration::FAILED;
    case storage::CalibrationState::kCancelled:
      return v1::Calibration::CANCELLED;
  }
  return v1::Calibration::STATE_UNSPECIFIED;
}

// A JointResult as an engine JointCalibration: its fitted curve and
// corrections, or the manual table when the joint kept it.
absl::StatusOr<pipeline::JointCalibration> JointFromProto(
    const v1::JointResult& j, const pipeline::JointCalibration& manual) {
  if (j.joint_status() != v1::JOINT_OK || j.curve_case() == v1::JointResult::CURVE_NOT_SET)
    return manual;
  absl::StatusOr<fit::FittedCurve> curve =
      fit::FittedCurveFromProto(j, absl::StrCat("stored curve of ", j.joint()));
  // The server wrote the result itself: a malformed one is its own fault.
  if (!curve.ok()) return absl::InternalError(curve.status().message());
  pipeline::JointCalibration c = pipeline::JointCalibration::Fitted(std::move(curve->fit));
  c.SetCorrection(curve->correction_offset_rad, curve->correction_gain);
  return c;
}

// The longest an RPC waits for a calibration worker to take its engine task
// when the client set no (earlier) deadline: every worker may be busy with a
// job for minutes, and the waiting call holds its RPC thread.
constexpr absl::Duration kMaxEngineTaskWait = absl::Minutes(2);

// Runs `fn` (engine work: model compiles, loop tests) on the job pool's
// workers, within the core budget, instead of on this RPC thread
// (CalibrationJobs::RunTask); inline when no pool is attached.
absl::Status RunOnPool(CalibrationJobs* jobs, const grpc::ServerContext& context,
                       const std::string& what, std::function<void()> fn) {
  if (jobs == nullptr) {
    fn();
    return absl::OkStatus();
  }
  absl::Time deadline = absl::Now() + kMaxEngineTaskWait;
  if (context.deadline() != std::chrono::system_clock::time_point::max()) {
    deadline = std::min(deadline, absl::FromChrono(context.deadline()));
  }
  return jobs->RunTask(what, std::move(fn), deadline, [&context] { return context.IsCancelled(); });
}

// Joint limits of compiled robot models, for Export, by the SHA-256 of the
// stored robot (model and config): a robot never changes once created, and a
// robot re-created under the same id with another model gets another key.
// Entries are small (a few numbers per joint); the cache is cleared when it
// reaches kMaxCachedRobots rather than tracking use.
using JointLimits = std::map<std::string, JointLimitsDeg>;
constexpr size_t kMaxCachedRobots = 1024;

struct JointLimitsCache {
  absl::Mutex mu;
  absl::flat_hash_map<std::string, JointLimits> by_robot ABSL_GUARDED_BY(mu);
};

JointLimitsCache& LimitsCache() {
  static JointLimitsCache* cache = new JointLimitsCache;
  return *cache;
}

std::optional<JointLimits> CachedJointLimits(const std::string& key) {
  JointLimitsCache& cache = LimitsCache();
  absl::MutexLock lock(&cache.mu);
  auto it = cache.by_robot.find(key);
  if (it == cache.by_robot.end()) return std::nullopt;
  return it->second;
}

void CacheJointLimits(const std::string& key, const JointLimits& limits) {
  JointLimitsCache& cache = LimitsCache();
  absl::MutexLock lock(&cache.mu);
  if (cache.by_robot.size() >= kMaxCachedRobots) cache.by_robot.clear();
  cache.by_robot[key] = limits;
}

}  // namespace

absl::StatusOr<CalibrationName> CalibServiceImpl::AuthorizeCalibration(
    const grpc::ServerContextBase* context, const std::string& name, const char* field,
    Action action, Principal* who_out) const {
  absl::StatusOr<Principal> who = Authenticate(context);
  if (!who.ok()) return who.status();
  absl::StatusOr<CalibrationName> calibration = ParseCalibrationName(name, field);
  if (!calibration.ok()) return calibration.status();
  if (absl::Status s = Authorize(*who, action, calibration->robot_id); !s.ok()) return s;
  if (who_out != nullptr) *who_out = *who;
  return calibration;
}

absl::StatusOr<v1::Calibration> CalibServiceImpl::ToCalibration(
    const storage::CalibrationRow& row) const {
  v1::Calibration c;
  if (!c.ParseFromString(row.body)) {
    return absl::InternalError(absl::StrCat("calibration ", row.id, ": stored record is corrupt"));
  }
  c.set_name(CalibrationResourceName(row.robot_id, row.id));
  c.set_state(StateToProto(row.state));
  c.set_current_stage(pipeline::StageToProto(row.stage));
  c.set_progress(row.progress);
  *c.mutable_create_time() = TimeUtil::MicrosecondsToTimestamp(row.create_time_us);
  if (row.start_time_us > 0) {
    *c.mutable_start_time() = TimeUtil::MicrosecondsToTimestamp(row.start_time_us);
  }
  if (row.finish_time_us > 0) {
    *c.mutable_finish_time() = TimeUtil::MicrosecondsToTimestamp(row.finish_time_us);
  }
  c.set_error_code(row.error_code);
  c.set_error_message(row.error_message);
  c.set_attempts(row.attempts);
  if (row.state == storage::CalibrationState::kSucceeded && !row.summary.empty() &&
      !c.mutable_summary()->ParseFromString(row.summary)) {
    return absl::InternalError(absl::StrCat("calibration ", row.id, ": stored summary is corrupt"));
  }
  return c;
}

absl::StatusOr<v1::CalibrationResult> CalibServiceImpl::LoadResult(const std::string& robot_id,
                                                                   const std::string& id) const {
  absl::StatusOr<storage::CalibrationRow> row = db_->GetCalibration(robot_id, id);
  if (!row.ok()) return row.status();
  if (row->state != storage::CalibrationState::kSucceeded) {
    return absl::FailedPreconditionError(
        absl::StrFormat("calibration %s is %s; only a SUCCEEDED calibration has a result",
                        CalibrationResourceName(robot_id, id),
                        v1::Calibration::State_Name(StateToProto(row->state))));
  }
  absl::StatusOr<std::string> bytes = db_->GetCalibrationResult(robot_id, id);
  if (!bytes.ok()) return bytes.status();
  v1::CalibrationResult result;
  if (!result.ParseFromString(*bytes)) {
    return absl::InternalError(absl::StrCat("calibration ", id, ": stored result is corrupt"));
  }
  pipeline::UpgradeStoredResult(&result);
  return result;
}

absl::StatusOr<v1::Calibration> CalibServiceImpl::DoCreateCalibration(
    const grpc::ServerContext* context, const v1::CreateCalibrationRequest& request) {
  absl::StatusOr<std::string> robot_id =
      AuthorizeRobot(context, request.parent(), "parent", Action::kCalibrate);
  if (!robot_id.ok()) return robot_id.status();
  if (request.request_id().size() > 128) {
    return absl::InvalidArgumentError("request_id: longer than 128 characters");
  }
  std::string id = request.calibration_id();
  if (id.empty() && !request.request_id().empty()) {
    // A retry without an id must find the first attempt: derive the id from
    // the idempotency key.
    id = absl::StrCat("cal-", HashSecret(*robot_id + "/" + request.request_id()).substr(0, 12));
  } else if (id.empty()) {
    id = GenerateId("cal");
  } else if (absl::Status s = ValidateId(id, "calibration_id"); !s.ok()) {
    return s;
  } else if (id == kManualCalibrationId || id == kActiveCalibrationId) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "calibration_id: \"%s\" is reserved (robots/{robot}/calibrations/%s names the robot's "
        "%s)",
        id, id, id == kManualCalibrationId ? "manual tables" : "active calibration"));
  }
  absl::StatusOr<v1::Robot> robot = LoadRobot(*robot_id);
  if (!robot.ok()) return robot.status();
  if (absl::Status s = CheckCalibrationRequest(*db_, *robot_id, *robot, request.calibration());
      !s.ok()) {
    return s;
  }
  // Only the inputs are stored in the body; the state lives in columns.
  v1::Calibration body;
  *body.mutable_sessions() = request.calibration().sessions();
  *body.mutable_options() = request.calibration().options();
  v1::CalibrationProvenance& provenance = *body.mutable_provenance();
  provenance.set_model_sha256(robot->model_snapshot().sha256());
  provenance.set_software_version(kSoftwareVersion);
  provenance.set_started_from(robot->active_calibration());
  if (absl::StatusOr<Principal> who = Authenticate(context); who.ok()) {
    provenance.set_created_by(absl::StrCat(who->token_id, " (", RoleName(who->role), ")"));
  }
  storage::CalibrationRow row;
  row.robot_id = *robot_id;
  row.id = id;
  row.request_id = request.request_id();
  row.body = body.SerializeAsString();
  absl::StatusOr<storage::CalibrationRow> stored = db_->CreateCalibration(std::move(row)).get();
  if (!stored.ok()) return stored.status();
  if (jobs_ != nullptr) jobs_->Wake();
  return ToCalibration(*stored);
}

grpc::Status CalibServiceImpl::CreateCalibration(grpc::ServerContext* context,
                                                 const v1::CreateCalibrationRequest* request,
                                                 v1::Calibration* response) {
  absl::StatusOr<v1::Calibration> c = DoCreateCalibration(context, *request);
  if (!c.ok()) return ToGrpcStatus(c.status());
  *response = std::move(*c);
  return grpc::Status::OK;
}

grpc::Status CalibServiceImpl::GetCalibration(grpc::ServerContext* context,
                                              const v1::GetCalibrationRequest* request,
                                              v1::Calibration* response) {
  absl::StatusOr<CalibrationName> name =
      AuthorizeCalibration(context, request->name(), "name", Action::kReadRobot);
  if (!name.ok()) return ToGrpcStatus(name.status());
  if (absl::Status s = ResolveActive(*name); !s.ok()) return ToGrpcStatus(s);
  absl::StatusOr<storage::CalibrationRow> row =
      db_->GetCalibration(name->robot_id, name->calibration_id);
  if (!row.ok()) return ToGrpcStatus(row.status());
  absl::StatusOr<v1::Calibration> c = ToCalibration(*row);
  if (!c.ok()) return ToGrpcStatus(c.status());
  *response = std::move(*c);
  return grpc::Status::OK;
}

grpc::Status CalibServiceImpl::ListCalibrations(grpc::ServerContext* context,
                                                const v1::ListCalibrationsRequest* request,
                                                v1::ListCalibrationsResponse* response) {
  absl::StatusOr<std::string> robot_id =
      AuthorizeRobot(context, request->parent(), "parent", Action::kReadRobot);
  if (!robot_id.ok()) return ToGrpcStatus(robot_id.status());
  absl::StatusOr<PageRequest> page = ParsePageRequest(request->page_size(), request->page_token());
  if (!page.ok()) return ToGrpcStatus(page.status());
  std::optional<storage::CalibrationState> state;
  if (request->state() != v1::Calibration::STATE_UNSPECIFIED) {
    if (!v1::Calibration::State_IsValid(request->state())) {
      return ToGrpcStatus(absl::InvalidArgumentError(
          absl::StrFormat("state = %d: not a Calibration.State", request->state())));
    }
    state = static_cast<storage::CalibrationState>(request->state());
  }
  absl::StatusOr<std::vector<storage::CalibrationRow>> rows =
      db_->ListCalibrations(*robot_id, page->after_id, page->size + 1, state);
  if (!rows.ok()) return ToGrpcStatus(rows.status());
  absl::StatusOr<std::string> next =
      AddPage(*rows, *page, [&](const storage::CalibrationRow& row) -> absl::Status {
        absl::StatusOr<v1::Calibration> c = ToCalibration(row);
        if (!c.ok()) return c.status();
        *response->add_calibrations() = std::move(*c);
        return absl::OkStatus();
      });
  if (!next.ok()) return ToGrpcStatus(next.status());
  response->set_next_page_token(*next);
  return grpc::Status::OK;
}

grpc::Status CalibServiceImpl::CancelCalibration(grpc::ServerContext* context,
                                                 const v1::CancelCalibrationRequest* request,
                                                 v1::Calibration* response) {
  absl::StatusOr<CalibrationName> name =
      AuthorizeCalibration(context, request->name(), "name", Action::kCalibrate);
  if (!name.ok()) return ToGrpcStatus(name.status());
  absl::StatusOr<storage::CalibrationRow> row =
      db_->CancelCalibration(name->robot_id, name->calibration_id).get();
  if (!row.ok()) return ToGrpcStatus(row.status());
  if (jobs_ != nullptr) jobs_->Cancel(name->robot_id, name->calibration_id);
  absl::StatusOr<v1::Calibration> c = ToCalibration(*row);
  if (!c.ok()) return ToGrpcStatus(c.status());
  *response = std::move(*c);
  return grpc::Status::OK;
}

grpc::Status CalibServiceImpl::GetCalibrationResult(grpc::ServerContext* context,
                                                    const v1::GetCalibrationResultRequest* request,
                                                    v1::CalibrationResult* response) {
  absl::StatusOr<CalibrationName> name =
      AuthorizeCalibration(context, request->name(), "name", Action::kReadRobot);
  if (!name.ok()) return ToGrpcStatus(name.status());
  if (absl::Status s = ResolveActive(*name); !s.ok()) return ToGrpcStatus(s);
  absl::StatusOr<v1::CalibrationResult> result = LoadResult(name->robot_id, name->calibration_id);
  if (!result.ok()) return ToGrpcStatus(result.status());
  if (!request->include_angles()) result->clear_angles();
  *response = std::move(*result);
  return grpc::Status::OK;
}

absl::StatusOr<v1::LoopTestResult> CalibServiceImpl::DoValidate(
    const grpc::ServerContext* context, const v1::ValidateCalibrationRequest& request) const {
  // "robots/{robot}/calibrations/manual" names the robot's manual tables;
  // ".../active" the active calibration, or the manual tables when there is
  // none (what the robot's driver is using either way).
  absl::StatusOr<CalibrationName> cal =
      AuthorizeCalibration(context, request.calibration(), "calibration", Action::kReadRobot);
  if (!cal.ok()) return cal.status();
  if (cal->calibration_id == kActiveCalibrationId) {
    absl::StatusOr<std::optional<storage::ActiveCalibrationChangeRow>> active =
        db_->GetActiveCalibration(cal->robot_id);
    if (!active.ok()) return active.status();
    cal->calibration_id = active->has_value() && !(*active)->to_id.empty()
                              ? (*active)->to_id
                              : std::string(kManualCalibrationId);
  }
  absl::StatusOr<SessionName> session = ParseSessionName(request.session(), "session");
  if (!session.ok()) return session.status();
  if (session->robot_id != cal->robot_id) {
    return absl::InvalidArgumentError(absl::StrFormat("session: %s is not a session of robots/%s",
                                                      request.session(), cal->robot_id));
  }
  // The model compile and the two loop tests are engine work: they run on a
  // calibration worker, within the core budget, not on this RPC thread.
  auto validate = [&]() -> absl::StatusOr<v1::LoopTestResult> {
    absl::StatusOr<v1::Robot> robot = LoadRobot(cal->robot_id);
    if (!robot.ok()) return robot.status();
    absl::StatusOr<ComposedModel> composed = ComposeRobot(*db_, *robot, options_.models_dir, nullptr);
    if (!composed.ok()) return composed.status();
    absl::StatusOr<std::vector<pipeline::JointCalibration>> manual =
        pipeline::ManualCalibrations(composed->spec);
    if (!manual.ok()) return manual.status();
    absl::StatusOr<std::vector<pipeline::JointCalibration>> calibration = manual;
    double offset_s = 0;
    if (cal->calibration_id != "manual") {
      absl::StatusOr<v1::CalibrationResult> result = LoadResult(cal->robot_id, cal->calibration_id);
      if (!result.ok()) return result.status();
      offset_s = result->clock_offset_s();
      for (const v1::JointResult& j : result->joints()) {
        const int k = composed->spec.SensorIndex(j.joint());
        if (k < 0) continue;
        absl::StatusOr<pipeline::JointCalibration> c = JointFromProto(j, (*calibration)[k]);
        if (!c.ok()) return c.status();
        (*calibration)[k] = *std::move(c);
      }
    }
    if (request.has_clock_offset_s()) offset_s = request.clock_offset_s();
    absl::StatusOr<pipeline::SessionData> data =
        LoadSessionData(*db_, session->robot_id, session->session_id);
    if (!data.ok()) return data.status();
    if (data->kind != pipeline::SessionKind::kLoopClosure) {
      return absl::FailedPreconditionError(
          absl::StrFormat("session: %s is not a LOOP_CLOSURE session", request.session()));
    }
    absl::StatusOr<pipeline::HandKinematics> kin = pipeline::HandKinematics::Create(*composed);
    if (!kin.ok()) return kin.status();
    pipeline::LoopTestOptions options;
    options.clock_offset_s = offset_s;
    // The contact error over time, at the job results' plot resolution.
    options.series_max_points = pipeline::CalibrationOptions{}.max_plot_samples;
    // The requested calibration, and the manual tables beside it.
    absl::StatusOr<pipeline::LoopTestStats> stats =
        pipeline::RunLoopTest(*kin, *data, *calibration, options);
    if (!stats.ok()) return stats.status();
    absl::StatusOr<pipeline::LoopTestStats> manual_stats =
        pipeline::RunLoopTest(*kin, *data, *manual, options);
    if (!manual_stats.ok()) return manual_stats.status();
    v1::LoopTestResult out;
    LoopTestToProto(request.session(), *manual_stats, *stats, &out);
    return out;
  };
  absl::StatusOr<v1::LoopTestResult> out = absl::InternalError("validation did not run");
  if (absl::Status s = RunOnPool(jobs_, *context, "ValidateCalibration", [&] { out = validate(); });
      !s.ok()) {
    return s;
  }
  return out;
}

grpc::Status CalibServiceImpl::ValidateCalibration(grpc::ServerContext* context,
                                                   const v1::ValidateCalibrationRequest* request,
                                                   v1::LoopTestResult* response) {
  absl::StatusOr<v1::LoopTestResult> r = DoValidate(context, *request);
  if (!r.ok()) return ToGrpcStatus(r.status());
  *response = std::move(*r);
  return grpc::Status::OK;
}

absl::StatusOr<v1::ExportCalibrationResponse> CalibServiceImpl::DoExport(
    const grpc::ServerContext* context, const v1::ExportCalibrationRequest& request) const {
  absl::StatusOr<CalibrationName> name =
      AuthorizeCalibration(context, request.name(), "name", Action::kReadRobot);
  if (!name.ok()) return name.status();
  if (absl::Status s = ResolveActive(*name); !s.ok()) return s;
  absl::StatusOr<v1::CalibrationResult> result = LoadResult(name->robot_id, name->calibration_id);
  if (!result.ok()) return result.status();
  result->clear_angles();
  absl::StatusOr<v1::Robot> robot = LoadRobot(name->robot_id);
  if (!robot.ok()) return robot.status();
  // The model's joint limits let the Shadow tables reach the raws of the
  // limit angles, which the driver will see even if the sessions never did.
  ExportContext context_info;
  context_info.created_by = "calibd";
  if (absl::StatusOr<storage::CalibrationRow> row =
          db_->GetCalibration(name->robot_id, name->calibration_id);
      row.ok() && row->finish_time_us > 0) {
    context_info.create_time =
        TimeUtil::ToString(TimeUtil::MicrosecondsToTimestamp(row->finish_time_us));
  }
  // Compiling the model is engine work: on a calibration worker, within the
  // core budget, once per robot (the limits are then cached). A model that
  // no longer compiles only loses the limits.
  const std::string robot_key = HashSecret(robot->SerializeAsString());
  std::optional<JointLimits> limits = CachedJointLimits(robot_key);
  if (!limits.has_value()) {
    limits.emplace();
    auto read_limits = [&] {
      absl::StatusOr<ComposedModel> composed = ComposeRobot(*db_, *robot, options_.models_dir, nullptr);
      if (!composed.ok()) return;
      for (int k = 0; k < composed->num_sensors(); ++k) {
        const JointRange range = composed->model.GetJointRange(composed->sensor_joint_ids[k]);
        if (!range.limited) continue;
        (*limits)[composed->spec.sensors[k].joint] = {range.lower * 180 / M_PI,
                                                      range.upper * 180 / M_PI};
      }
    };
    if (absl::Status s = RunOnPool(jobs_, *context, "ExportCalibration", read_limits); !s.ok()) {
      return s;
    }
    CacheJointLimits(robot_key, *limits);
  }
  context_info.joint_limits_deg = *std::move(limits);
  v1::ExportCalibrationResponse out;
  switch (request.format()) {
    case v1::ExportCalibrationRequest::JSON: {
      absl::StatusOr<std::string> json = ExportJson(*result, *robot, context_info);
      if (!json.ok()) return json.status();
      out.set_content(*std::move(json));
      out.set_file_name(absl::StrCat(name->calibration_id, ".json"));
      return out;
    }
    case v1::ExportCalibrationRequest::SHADOW_YAML: {
      const double bound =
          request.max_interpolation_error_deg() > 0 ? request.max_interpolation_error_deg() : 0.05;
      if (!(bound >= 0.001 && bound <= 5)) {
        return absl::InvalidArgumentError(
            absl::StrFormat("max_interpolation_error_deg = %g: must be in [0.001, 5]", bound));
      }
      absl::StatusOr<ShadowYamlExport> yaml =
          ExportShadowYaml(*result, *robot, bound, context_info);
      if (!yaml.ok()) return yaml.status();
      out.set_content(std::move(yaml->yaml));
      out.set_file_name("calibration.yaml");
      out.set_max_table_points(yaml->max_table_points);
      out.set_max_interpolation_error_deg(yaml->max_interpolation_error_deg);
      return out;
    }
    case v1::ExportCalibrationRequest::PAPER: {
      absl::StatusOr<std::string> paper = ExportPaperForm(*result, *robot, context_info);
      if (!paper.ok()) return paper.status();
      out.set_content(*std::move(paper));
      out.set_file_name(absl::StrCat(name->calibration_id, ".paper.yaml"));
      return out;
    }
    case v1::ExportCalibrationRequest::MJCF: {
      // The main document of the robot's model snapshot (the file it was
      // created with, uploaded or built in).
      if (robot->model_case() == v1::Robot::MODEL_NOT_SET) {
        return absl::FailedPreconditionError(absl::StrCat(robot->name(), ": the robot has no model"));
      }
      absl::StatusOr<ModelBundle> bundle = LoadRobotModel(*db_, *robot, options_.models_dir);
      if (!bundle.ok()) return bundle.status();
      absl::StatusOr<std::string> corrected =
          ExportCorrectedMjcf(*result, bundle->mjcf, *robot, context_info);
      if (!corrected.ok()) return corrected.status();
      out.set_content(*std::move(corrected));
      out.set_file_name(absl::StrCat(name->robot_id, "_corrected.xml"));
      return out;
    }
    default:
      return absl::InvalidArgumentError(
          "format: choose JSON, SHADOW_YAML, PAPER or MJCF (FORMAT_UNSPECIFIED is not a format)");
  }
}

grpc::Status CalibServiceImpl::ExportCalibration(grpc::ServerContext* context,
                                                 const v1::ExportCalibrationRequest* request,
                                                 v1::ExportCalibrationResponse* response) {
  absl::StatusOr<v1::ExportCalibrationResponse> r = DoExport(context, *request);
  if (!r.ok()) return ToGrpcStatus(r.status());
  *response = std::move(*r);
  return grpc::Status::OK;
}

}  // namespace calib::server
