// SetActiveCalibration and ListActiveCalibrationChanges: which calibration a
// robot's driver should load, and the record of every change (storage keeps
// it as an append-only history, active_calibration_ops.cc).
#include <google/protobuf/util/time_util.h>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "server/calib_service.h"
#include "server/resource_names.h"
#include "server/status_convert.h"

namespace calib::server {
namespace {

using google::protobuf::util::TimeUtil;

constexpr size_t kMaxReasonChars = 1000;

v1::ActiveCalibrationChange ToProto(const storage::ActiveCalibrationChangeRow& row) {
  v1::ActiveCalibrationChange change;
  change.set_robot(RobotName(row.robot_id));
  change.set_change_id(row.change_id);
  if (row.time_us > 0) *change.mutable_time() = TimeUtil::MicrosecondsToTimestamp(row.time_us);
  change.set_principal(row.principal);
  if (!row.from_id.empty()) {
    change.set_from_calibration(CalibrationResourceName(row.robot_id, row.from_id));
  }
  if (!row.to_id.empty()) change.set_to_calibration(CalibrationResourceName(row.robot_id, row.to_id));
  change.set_reason(row.reason);
  change.set_recorded(row.recorded);
  return change;
}

}  // namespace

absl::Status CalibServiceImpl::ResolveActive(CalibrationName& name) const {
  if (name.calibration_id != kActiveCalibrationId) return absl::OkStatus();
  absl::StatusOr<std::optional<storage::ActiveCalibrationChangeRow>> active =
      db_->GetActiveCalibration(name.robot_id);
  if (!active.ok()) return active.status();
  if (!active->has_value() || (*active)->to_id.empty()) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "robots/%s has no active calibration (its manual tables are in use); set one with "
        "SetActiveCalibration (calibctl calibration activate %s/CALIBRATION)",
        name.robot_id, name.robot_id));
  }
  name.calibration_id = (*active)->to_id;
  return absl::OkStatus();
}

absl::StatusOr<v1::ActiveCalibrationChange> CalibServiceImpl::DoSetActiveCalibration(
    const grpc::ServerContext* context, const v1::SetActiveCalibrationRequest& r) {
  Principal who;
  absl::StatusOr<Principal> authenticated = Authenticate(context);
  if (!authenticated.ok()) return authenticated.status();
  who = *authenticated;
  absl::StatusOr<std::string> robot_id = ParseRobotName(r.robot(), "robot");
  if (!robot_id.ok()) return robot_id.status();
  if (absl::Status s = Authorize(who, Action::kCalibrate, *robot_id); !s.ok()) return s;
  if (r.reason().size() > kMaxReasonChars) {
    return absl::InvalidArgumentError(
        absl::StrFormat("reason: %d characters; at most %d", r.reason().size(), kMaxReasonChars));
  }
  std::string calibration_id;  // "": none, the manual tables
  if (!r.calibration().empty()) {
    absl::StatusOr<CalibrationName> name = ParseCalibrationName(r.calibration(), "calibration");
    if (!name.ok()) return name.status();
    if (name->robot_id != *robot_id) {
      return absl::InvalidArgumentError(
          absl::StrFormat("calibration: %s is not a calibration of robots/%s",
                          QuoteForError(r.calibration()), *robot_id));
    }
    if (name->calibration_id == kActiveCalibrationId) {
      return absl::InvalidArgumentError(
          "calibration: \"active\" names the active calibration itself; name a calibration");
    }
    if (name->calibration_id != kManualCalibrationId) calibration_id = name->calibration_id;
  }
  absl::StatusOr<storage::ActiveCalibrationChangeRow> change =
      db_->SetActiveCalibration(*robot_id, calibration_id,
                                absl::StrCat(who.token_id, " (", RoleName(who.role), ")"),
                                r.reason())
          .get();
  if (!change.ok()) return change.status();
  return ToProto(*change);
}

grpc::Status CalibServiceImpl::SetActiveCalibration(grpc::ServerContext* context,
                                                    const v1::SetActiveCalibrationRequest* request,
                                                    v1::ActiveCalibrationChange* response) {
  absl::StatusOr<v1::ActiveCalibrationChange> change = DoSetActiveCalibration(context, *request);
  if (!change.ok()) return ToGrpcStatus(change.status());
  *response = *std::move(change);
  return grpc::Status::OK;
}

grpc::Status CalibServiceImpl::ListActiveCalibrationChanges(
    grpc::ServerContext* context, const v1::ListActiveCalibrationChangesRequest* request,
    v1::ListActiveCalibrationChangesResponse* response) {
  absl::StatusOr<std::string> robot_id =
      AuthorizeRobot(context, request->robot(), "robot", Action::kReadRobot);
  if (!robot_id.ok()) return ToGrpcStatus(robot_id.status());
  absl::StatusOr<std::vector<storage::ActiveCalibrationChangeRow>> changes =
      db_->ListActiveCalibrationChanges(*robot_id);
  if (!changes.ok()) return ToGrpcStatus(changes.status());
  for (const storage::ActiveCalibrationChangeRow& row : *changes) {
    *response->add_changes() = ToProto(row);
  }
  return grpc::Status::OK;
}

}  // namespace calib::server
