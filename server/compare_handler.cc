// CompareCalibrations: two stored results (or a robot's manual tables)
// compared joint by joint (calibration_compare.h).
#include <cmath>

#include "absl/strings/str_format.h"
#include "server/calib_service.h"
#include "server/calibration_compare.h"
#include "server/resource_names.h"
#include "server/status_convert.h"

namespace calib::server {

absl::StatusOr<CalibServiceImpl::NamedResult> CalibServiceImpl::LoadComparable(
    const grpc::ServerContext* context, const std::string& name, const char* field) const {
  absl::StatusOr<CalibrationName> cal =
      AuthorizeCalibration(context, name, field, Action::kReadRobot);
  if (!cal.ok()) return cal.status();
  if (cal->calibration_id == kManualCalibrationId) {
    absl::StatusOr<v1::Robot> robot = LoadRobot(cal->robot_id);
    if (!robot.ok()) return robot.status();
    return NamedResult{CalibrationResourceName(cal->robot_id, kManualCalibrationId),
                       ManualTablesAsResult(robot->config())};
  }
  if (absl::Status s = ResolveActive(*cal); !s.ok()) {
    return absl::Status(s.code(), absl::StrCat(field, ": ", s.message()));
  }
  absl::StatusOr<v1::CalibrationResult> result = LoadResult(cal->robot_id, cal->calibration_id);
  if (!result.ok()) return result.status();
  return NamedResult{CalibrationResourceName(cal->robot_id, cal->calibration_id),
                     *std::move(result)};
}

grpc::Status CalibServiceImpl::CompareCalibrations(grpc::ServerContext* context,
                                                   const v1::CompareCalibrationsRequest* request,
                                                   v1::CompareCalibrationsResponse* response) {
  const double threshold = request->threshold_sigma() == 0 ? 3.0 : request->threshold_sigma();
  if (!(threshold > 0 && threshold <= 100)) {
    return ToGrpcStatus(absl::InvalidArgumentError(absl::StrFormat(
        "threshold_sigma: %g; must be in (0, 100] (0: the default 3)", request->threshold_sigma())));
  }
  absl::StatusOr<NamedResult> a = LoadComparable(context, request->a(), "a");
  if (!a.ok()) return ToGrpcStatus(a.status());
  absl::StatusOr<NamedResult> b = LoadComparable(context, request->b(), "b");
  if (!b.ok()) return ToGrpcStatus(b.status());
  *response = CompareResults(a->result, b->result, threshold);
  response->set_a(a->name);
  response->set_b(b->name);
  response->set_threshold_sigma(threshold);
  return grpc::Status::OK;
}

}  // namespace calib::server
