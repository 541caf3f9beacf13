// Robots and sessions. Uploads and reads are in sample_service.cc.
#include "server/calib_service.h"

#include <google/protobuf/util/json_util.h>
#include <google/protobuf/util/time_util.h>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "calib/compose.h"
#include "calib/model.h"
#include "server/calibration_jobs.h"
#include "server/model_snapshot.h"
#include "server/resource_names.h"
#include "server/robot_validation.h"
#include "server/status_convert.h"

namespace calib::server {
namespace {

using google::protobuf::util::TimeUtil;

google::protobuf::Timestamp FromMicros(int64_t us) { return TimeUtil::MicrosecondsToTimestamp(us); }

absl::Status CheckRequestId(const std::string& request_id) {
  if (request_id.size() > 128) {
    return absl::InvalidArgumentError(
        absl::StrFormat("request_id has %d characters; must have at most 128", request_id.size()));
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status ServiceOptions::Validate() const {
  if (models_dir.empty()) return absl::InvalidArgumentError("models_dir is empty");
  if (limits.max_batch_bytes < 1024) {
    return absl::InvalidArgumentError(
        absl::StrFormat("max_batch_bytes is %d; must be >= 1024", limits.max_batch_bytes));
  }
  if (upload_window < 1) {
    return absl::InvalidArgumentError(
        absl::StrFormat("upload_window is %d; must be >= 1", upload_window));
  }
  if (upload_workers < 1) {
    return absl::InvalidArgumentError(
        absl::StrFormat("upload_workers is %d; must be >= 1", upload_workers));
  }
  if (read_workers < 1) {
    return absl::InvalidArgumentError(
        absl::StrFormat("read_workers is %d; must be >= 1", read_workers));
  }
  if (max_inflight_bytes < limits.max_batch_bytes) {
    return absl::InvalidArgumentError(
        absl::StrFormat("max_inflight_bytes is %d; must be >= max_batch_bytes (%d)",
                        max_inflight_bytes, limits.max_batch_bytes));
  }
  if (max_import_bytes < 1024) {
    return absl::InvalidArgumentError(
        absl::StrFormat("max_import_bytes is %d; must be >= 1024", max_import_bytes));
  }
  if (absl::Status s = streams.Validate(); !s.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("streams.", s.message()));
  }
  if (absl::Status s = mjcf_limits.Validate(); !s.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("mjcf_limits.", s.message()));
  }
  return absl::OkStatus();
}

CalibServiceImpl::CalibServiceImpl(storage::Database* db, ServiceOptions options)
    : db_(db),
      options_(std::move(options)),
      auth_(db),
      upload_workers_(options_.upload_workers, options_.worker_thread_start),
      read_workers_(options_.read_workers, options_.worker_thread_start),
      streams_(options_.streams, [this](bool can_take_work) {
        if (capacity_listener_) capacity_listener_(can_take_work);
      }) {}

absl::StatusOr<Principal> CalibServiceImpl::Authenticate(const grpc::ServerContextBase* context) const {
  return auth_.Authenticate(context->client_metadata());
}

absl::StatusOr<std::string> CalibServiceImpl::AuthorizeRobot(const grpc::ServerContextBase* context,
                                                             const std::string& name,
                                                             const char* field,
                                                             Action action) const {
  absl::StatusOr<Principal> who = Authenticate(context);
  if (!who.ok()) return who.status();
  absl::StatusOr<std::string> robot_id = ParseRobotName(name, field);
  if (!robot_id.ok()) return robot_id.status();
  if (absl::Status s = Authorize(*who, action, *robot_id); !s.ok()) return s;
  return robot_id;
}

absl::StatusOr<SessionName> CalibServiceImpl::AuthorizeSession(const grpc::ServerContextBase* context,
                                                               const std::string& name,
                                                               const char* field,
                                                               Action action, Principal* who_out) const {
  absl::StatusOr<Principal> who = Authenticate(context);
  if (!who.ok()) return who.status();
  absl::StatusOr<SessionName> session = ParseSessionName(name, field);
  if (!session.ok()) return session.status();
  if (absl::Status s = Authorize(*who, action, session->robot_id); !s.ok()) return s;
  if (who_out != nullptr) *who_out = *who;
  return session;
}

// --- Robots -----------------------------------------------------------------

absl::StatusOr<Principal> CalibServiceImpl::AdmitStream(const grpc::ServerContextBase* context,
                                                       SupervisedStream* stream) {
  absl::StatusOr<Principal> who = Authenticate(context);
  if (!who.ok()) return who.status();
  if (shutting_down_.load()) {
    return absl::UnavailableError("calibd is shutting down; retry against the restarted server");
  }
  if (absl::Status s = streams_.Admit(who->token_id, stream); !s.ok()) return s;
  return who;
}

absl::StatusOr<v1::RobotConfig> CalibServiceImpl::BuiltinConfig(
    const std::string& model_name) const {
  absl::StatusOr<BuiltinModelPaths> paths = FindBuiltinModel(options_.models_dir, model_name);
  if (!paths.ok()) return paths.status();
  absl::StatusOr<std::string> json = ReadFileToString(paths->config_path);
  if (!json.ok()) return absl::InternalError(json.status().message());
  v1::RobotConfig config;
  auto parsed = google::protobuf::util::JsonStringToMessage(*json, &config);
  if (!parsed.ok()) {
    return absl::InternalError(
        absl::StrFormat("%s: %s", paths->config_path, std::string(parsed.message())));
  }
  return config;
}

absl::StatusOr<ModelBundle> CalibServiceImpl::ResolveAndValidateModel(v1::Robot& robot) const {
  absl::StatusOr<ModelBundle> bundle =
      RobotModelBundle(robot, options_.models_dir, options_.bundle_limits);
  if (!bundle.ok()) return bundle.status();
  if (robot.model_case() == v1::Robot::kBuiltinModel) {
    // An empty config means "the built-in robot as shipped".
    if (robot.config().ByteSizeLong() == 0) {
      absl::StatusOr<v1::RobotConfig> config = BuiltinConfig(robot.builtin_model());
      if (!config.ok()) return config.status();
      *robot.mutable_config() = *std::move(config);
    }
  }
  // The model alone (an empty spec adds nothing), compiled from the bundle
  // through MuJoCo's VFS, as every later use compiles the snapshot.
  absl::StatusOr<ComposedModel> model =
      ComposeModelBundle(*bundle, RobotSpec{}, {.mjcf_limits = options_.mjcf_limits});
  if (!model.ok()) return model.status();
  if (absl::Status s = ValidateRobotConfig(robot.config(), model->model); !s.ok()) return s;
  const mjModel& mj = model->model.mj();
  robot.mutable_model_summary()->set_joints(mj.njnt);
  robot.mutable_model_summary()->set_bodies(mj.nbody);
  robot.mutable_model_summary()->set_sites(mj.nsite);
  robot.clear_mjcf_files();
  *robot.mutable_model_snapshot() = DescribeModelSnapshot(*bundle, ModelBundleSha256Hex(*bundle));
  return bundle;
}

absl::StatusOr<v1::Robot> CalibServiceImpl::DoCreateRobot(const Principal& who,
                                                          const v1::CreateRobotRequest& request) {
  if (absl::Status s = Authorize(who, Action::kManageRobots, ""); !s.ok()) return s;
  if (absl::Status s = CheckRequestId(request.request_id()); !s.ok()) return s;
  std::string robot_id = request.robot_id();
  if (robot_id.empty()) {
    robot_id = GenerateId("robot");
  } else if (absl::Status s = ValidateId(robot_id, "robot_id"); !s.ok()) {
    return s;
  }
  if (!request.has_robot()) return absl::InvalidArgumentError("robot: missing");
  if (request.robot().display_name().size() > 256) {
    return absl::InvalidArgumentError("robot.display_name: longer than 256 characters");
  }

  v1::Robot robot = request.robot();
  robot.clear_name();
  robot.clear_create_time();
  robot.clear_model_summary();
  robot.clear_model_snapshot();
  absl::StatusOr<ModelBundle> bundle = ResolveAndValidateModel(robot);
  if (!bundle.ok()) return bundle.status();

  storage::RobotRow row{.id = robot_id,
                        .request_id = request.request_id(),
                        .body = robot.SerializeAsString(),
                        .create_time_us = 0,
                        .model_sha256 = robot.model_snapshot().sha256(),
                        .model_snapshot = SerializeModelSnapshot(*bundle)};
  absl::StatusOr<storage::RobotRow> stored = db_->CreateRobot(std::move(row)).get();
  if (!stored.ok()) return stored.status();
  return LoadRobot(stored->id);
}

absl::StatusOr<v1::Robot> CalibServiceImpl::LoadRobot(const std::string& robot_id) const {
  absl::StatusOr<storage::RobotRow> row = db_->GetRobot(robot_id);
  if (!row.ok()) return row.status();
  v1::Robot robot;
  if (!robot.ParseFromString(row->body)) {
    return absl::DataLossError(absl::StrFormat("robots/%s: stored record is corrupt", robot_id));
  }
  robot.set_name(RobotName(row->id));
  *robot.mutable_create_time() = FromMicros(row->create_time_us);
  absl::StatusOr<std::optional<storage::ActiveCalibrationChangeRow>> active =
      db_->GetActiveCalibration(robot_id);
  if (!active.ok()) return active.status();
  if (active->has_value() && !(*active)->to_id.empty()) {
    robot.set_active_calibration(CalibrationResourceName(robot_id, (*active)->to_id));
    *robot.mutable_active_since() = FromMicros((*active)->time_us);
  }
  return robot;
}

grpc::Status CalibServiceImpl::CreateRobot(grpc::ServerContext* context,
                                           const v1::CreateRobotRequest* request,
                                           v1::Robot* response) {
  absl::StatusOr<Principal> who = Authenticate(context);
  if (!who.ok()) return ToGrpcStatus(who.status());
  absl::StatusOr<v1::Robot> robot = DoCreateRobot(*who, *request);
  if (!robot.ok()) return ToGrpcStatus(robot.status());
  *response = std::move(*robot);
  return grpc::Status::OK;
}

grpc::Status CalibServiceImpl::GetRobot(grpc::ServerContext* context,
                                        const v1::GetRobotRequest* request, v1::Robot* response) {
  absl::StatusOr<std::string> robot_id =
      AuthorizeRobot(context, request->name(), "name", Action::kReadRobot);
  if (!robot_id.ok()) return ToGrpcStatus(robot_id.status());
  absl::StatusOr<v1::Robot> robot = LoadRobot(*robot_id);
  if (!robot.ok()) return ToGrpcStatus(robot.status());
  *response = std::move(*robot);
  return grpc::Status::OK;
}

grpc::Status CalibServiceImpl::ListRobots(grpc::ServerContext* context,
                                          const v1::ListRobotsRequest* request,
                                          v1::ListRobotsResponse* response) {
  absl::StatusOr<Principal> who = Authenticate(context);
  if (!who.ok()) return ToGrpcStatus(who.status());
  absl::StatusOr<PageRequest> page = ParsePageRequest(request->page_size(), request->page_token());
  if (!page.ok()) return ToGrpcStatus(page.status());

  // A robot token sees only its own robot.
  if (who->role == storage::Role::kRobot) {
    if (page->after_id.empty()) {
      absl::StatusOr<v1::Robot> robot = LoadRobot(who->robot_id);
      if (robot.ok()) *response->add_robots() = std::move(*robot);
    }
    return grpc::Status::OK;
  }
  // Fetch one extra row to know whether another page follows.
  absl::StatusOr<std::vector<storage::RobotRow>> rows =
      db_->ListRobots(page->after_id, page->size + 1);
  if (!rows.ok()) return ToGrpcStatus(rows.status());
  absl::StatusOr<std::string> next =
      AddPage(*rows, *page, [&](const storage::RobotRow& row) -> absl::Status {
        absl::StatusOr<v1::Robot> robot = LoadRobot(row.id);
        if (!robot.ok()) return robot.status();
        *response->add_robots() = std::move(*robot);
        return absl::OkStatus();
      });
  if (!next.ok()) return ToGrpcStatus(next.status());
  response->set_next_page_token(*next);
  return grpc::Status::OK;
}

grpc::Status CalibServiceImpl::DeleteRobot(grpc::ServerContext* context,
                                           const v1::DeleteRobotRequest* request,
                                           google::protobuf::Empty*) {
  absl::StatusOr<Principal> who = Authenticate(context);
  if (!who.ok()) return ToGrpcStatus(who.status());
  if (absl::Status s = Authorize(*who, Action::kManageRobots, ""); !s.ok()) return ToGrpcStatus(s);
  absl::StatusOr<std::string> robot_id = ParseRobotName(request->name(), "name");
  if (!robot_id.ok()) return ToGrpcStatus(robot_id.status());
  absl::Status deleted = db_->DeleteRobot(*robot_id, request->force()).get();
  // Its running jobs lost their rows with it: stop them now rather than let
  // them run to the end for nothing.
  if (deleted.ok() && jobs_ != nullptr) jobs_->CancelRobot(*robot_id);
  return ToGrpcStatus(deleted);
}

// --- Sessions ---------------------------------------------------------------

absl::StatusOr<v1::Session> CalibServiceImpl::ToSession(const storage::SessionRow& row,
                                                        const v1::RobotConfig& config) const {
  v1::Session session;
  if (!session.ParseFromString(row.body)) {
    return absl::DataLossError(
        absl::StrFormat("%s: stored record is corrupt", SessionResourceName(row.robot_id, row.id)));
  }
  session.set_name(SessionResourceName(row.robot_id, row.id));
  session.set_state(row.state == storage::SessionState::kSealed ? v1::Session::SEALED
                                                                : v1::Session::OPEN);
  *session.mutable_create_time() = FromMicros(row.create_time_us);
  if (row.seal_time_us > 0) *session.mutable_seal_time() = FromMicros(row.seal_time_us);
  absl::StatusOr<std::vector<std::string>> summaries = db_->BatchSummaries(row.robot_id, row.id);
  if (!summaries.ok()) return summaries.status();
  *session.mutable_stats() = AggregateStats(config, *summaries);
  return session;
}

absl::StatusOr<v1::Session> CalibServiceImpl::DoCreateSession(
    const Principal& who, const v1::CreateSessionRequest& request) {
  absl::StatusOr<std::string> robot_id = ParseRobotName(request.parent(), "parent");
  if (!robot_id.ok()) return robot_id.status();
  if (absl::Status s = Authorize(who, Action::kWriteSession, *robot_id); !s.ok()) return s;
  if (absl::Status s = CheckRequestId(request.request_id()); !s.ok()) return s;
  std::string session_id = request.session_id();
  if (session_id.empty()) {
    session_id = GenerateId("session");
  } else if (absl::Status s = ValidateId(session_id, "session_id"); !s.ok()) {
    return s;
  }
  absl::StatusOr<v1::Robot> robot = LoadRobot(*robot_id);
  if (!robot.ok()) return robot.status();

  // Kind and loop-closure fingertips must fit the robot.
  const v1::Session& in = request.session();
  if (in.kind() == v1::Session::KIND_UNSPECIFIED) {
    return absl::InvalidArgumentError("session.kind: missing; use TRACKING or LOOP_CLOSURE");
  }
  if (in.kind() == v1::Session::TRACKING && in.loop_fingertips_size() > 0) {
    return absl::InvalidArgumentError(
        "session.loop_fingertips: only LOOP_CLOSURE sessions name fingertips");
  }
  if (in.kind() == v1::Session::LOOP_CLOSURE) {
    if (in.loop_fingertips_size() != 2 || in.loop_fingertips(0) == in.loop_fingertips(1)) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "session.loop_fingertips: a LOOP_CLOSURE session needs two different fingertips; got "
          "[%s]",
          absl::StrJoin(in.loop_fingertips(), ", ")));
    }
    for (int i = 0; i < 2; ++i) {
      bool known = false;
      std::vector<std::string> names;
      for (const auto& tip : robot->config().fingertips()) {
        known |= tip.name() == in.loop_fingertips(i);
        names.push_back(tip.name());
      }
      if (!known) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "session.loop_fingertips[%d]: %s is not a fingertip of %s (has: %s)", i,
            QuoteForError(in.loop_fingertips(i)), robot->name(), absl::StrJoin(names, ", ")));
      }
    }
  }
  if (in.description().size() > 4096) {
    return absl::InvalidArgumentError("session.description: longer than 4096 characters");
  }

  v1::Session body;
  body.set_kind(in.kind());
  *body.mutable_loop_fingertips() = in.loop_fingertips();
  body.set_description(in.description());
  storage::SessionRow row{.robot_id = *robot_id,
                          .id = session_id,
                          .request_id = request.request_id(),
                          .body = body.SerializeAsString()};
  absl::StatusOr<storage::SessionRow> stored = db_->CreateSession(std::move(row)).get();
  if (!stored.ok()) return stored.status();
  return ToSession(*stored, robot->config());
}

grpc::Status CalibServiceImpl::CreateSession(grpc::ServerContext* context,
                                             const v1::CreateSessionRequest* request,
                                             v1::Session* response) {
  absl::StatusOr<Principal> who = Authenticate(context);
  if (!who.ok()) return ToGrpcStatus(who.status());
  absl::StatusOr<v1::Session> session = DoCreateSession(*who, *request);
  if (!session.ok()) return ToGrpcStatus(session.status());
  *response = std::move(*session);
  return grpc::Status::OK;
}

grpc::Status CalibServiceImpl::GetSession(grpc::ServerContext* context,
                                          const v1::GetSessionRequest* request,
                                          v1::Session* response) {
  absl::StatusOr<SessionName> name =
      AuthorizeSession(context, request->name(), "name", Action::kReadRobot);
  if (!name.ok()) return ToGrpcStatus(name.status());
  absl::StatusOr<v1::Robot> robot = LoadRobot(name->robot_id);
  if (!robot.ok()) return ToGrpcStatus(robot.status());
  absl::StatusOr<storage::SessionRow> row = db_->GetSession(name->robot_id, name->session_id);
  if (!row.ok()) return ToGrpcStatus(row.status());
  absl::StatusOr<v1::Session> session = ToSession(*row, robot->config());
  if (!session.ok()) return ToGrpcStatus(session.status());
  *response = std::move(*session);
  return grpc::Status::OK;
}

grpc::Status CalibServiceImpl::ListSessions(grpc::ServerContext* context,
                                            const v1::ListSessionsRequest* request,
                                            v1::ListSessionsResponse* response) {
  absl::StatusOr<std::string> robot_id =
      AuthorizeRobot(context, request->parent(), "parent", Action::kReadRobot);
  if (!robot_id.ok()) return ToGrpcStatus(robot_id.status());
  absl::StatusOr<PageRequest> page = ParsePageRequest(request->page_size(), request->page_token());
  if (!page.ok()) return ToGrpcStatus(page.status());
  absl::StatusOr<v1::Robot> robot = LoadRobot(*robot_id);
  if (!robot.ok()) return ToGrpcStatus(robot.status());

  absl::StatusOr<std::vector<storage::SessionRow>> rows =
      db_->ListSessions(*robot_id, page->after_id, page->size + 1);
  if (!rows.ok()) return ToGrpcStatus(rows.status());
  absl::StatusOr<std::string> next =
      AddPage(*rows, *page, [&](const storage::SessionRow& row) -> absl::Status {
        absl::StatusOr<v1::Session> session = ToSession(row, robot->config());
        if (!session.ok()) return session.status();
        *response->add_sessions() = std::move(*session);
        return absl::OkStatus();
      });
  if (!next.ok()) return ToGrpcStatus(next.status());
  response->set_next_page_token(*next);
  return grpc::Status::OK;
}

grpc::Status CalibServiceImpl::SealSession(grpc::ServerContext* context,
                                           const v1::SealSessionRequest* request,
                                           v1::Session* response) {
  absl::StatusOr<SessionName> name =
      AuthorizeSession(context, request->name(), "name", Action::kWriteSession);
  if (!name.ok()) return ToGrpcStatus(name.status());
  absl::StatusOr<v1::Robot> robot = LoadRobot(name->robot_id);
  if (!robot.ok()) return ToGrpcStatus(robot.status());
  absl::StatusOr<storage::SessionRow> row =
      db_->SealSession(name->robot_id, name->session_id).get();
  if (!row.ok()) return ToGrpcStatus(row.status());
  absl::StatusOr<v1::Session> session = ToSession(*row, robot->config());
  if (!session.ok()) return ToGrpcStatus(session.status());
  *response = std::move(*session);
  return grpc::Status::OK;
}

grpc::Status CalibServiceImpl::DeleteSession(grpc::ServerContext* context,
                                             const v1::DeleteSessionRequest* request,
                                             google::protobuf::Empty*) {
  absl::StatusOr<SessionName> name =
      AuthorizeSession(context, request->name(), "name", Action::kDeleteSession);
  if (!name.ok()) return ToGrpcStatus(name.status());
  return ToGrpcStatus(db_->DeleteSession(name->robot_id, name->session_id).get());
}

}  // namespace calib::server
