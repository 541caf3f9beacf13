// ImportManualCalibration: Shadow calibration.yaml jig tables merged into a
// robot config by the reader `calibctl robot create --manual-calibration`
// uses (formats/shadow_calibration.h). A pure conversion: nothing is stored,
// so any authenticated caller may use it.
#include "absl/strings/str_format.h"
#include "formats/shadow_calibration.h"
#include "server/calib_service.h"
#include "server/status_convert.h"

namespace calib::server {
namespace {

// calibration.yaml files are a few KB; this leaves room for any hand.
constexpr int64_t kMaxManualCalibrationBytes = int64_t{4} << 20;
constexpr int kMaxSkipJoints = 1024;

formats::ShadowImportOptions ImportOptions(const v1::ImportManualCalibrationRequest& r) {
  formats::ShadowImportOptions options;
  options.repair_tables = r.repair_tables();
  options.skip_joints.assign(r.skip_joints().begin(), r.skip_joints().end());
  options.joint_prefix = r.joint_prefix();
  return options;
}

// The request's own fields, before any parsing.
absl::Status CheckRequest(const v1::ImportManualCalibrationRequest& r) {
  if (r.base_case() == v1::ImportManualCalibrationRequest::BASE_NOT_SET) {
    return absl::InvalidArgumentError(
        "base: missing; set config (the robot config to merge into) or builtin_model");
  }
  if (r.content().empty()) return absl::InvalidArgumentError("content: empty");
  if (static_cast<int64_t>(r.content().size()) > kMaxManualCalibrationBytes) {
    return absl::InvalidArgumentError(
        absl::StrFormat("content: %d bytes; a calibration.yaml may hold at most %d",
                        r.content().size(), kMaxManualCalibrationBytes));
  }
  if (r.file_name().size() > 256) {
    return absl::InvalidArgumentError("file_name: longer than 256 characters");
  }
  if (r.joint_prefix().size() > 64) {
    return absl::InvalidArgumentError("joint_prefix: longer than 64 characters");
  }
  if (r.skip_joints_size() > kMaxSkipJoints) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "skip_joints: %d names; at most %d", r.skip_joints_size(), kMaxSkipJoints));
  }
  for (int i = 0; i < r.skip_joints_size(); ++i) {
    if (r.skip_joints(i).empty() || r.skip_joints(i).size() > 256) {
      return absl::InvalidArgumentError(
          absl::StrFormat("skip_joints[%d]: must be 1-256 characters", i));
    }
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<v1::ImportManualCalibrationResponse> CalibServiceImpl::DoImportManualCalibration(
    const grpc::ServerContext* context, const v1::ImportManualCalibrationRequest& r) const {
  if (absl::StatusOr<Principal> who = Authenticate(context); !who.ok()) return who.status();
  if (absl::Status s = CheckRequest(r); !s.ok()) return s;
  v1::RobotConfig config;
  if (r.base_case() == v1::ImportManualCalibrationRequest::kConfig) {
    config = r.config();
  } else {
    absl::StatusOr<v1::RobotConfig> builtin = BuiltinConfig(r.builtin_model());
    if (!builtin.ok()) {
      return absl::Status(builtin.status().code(),
                          absl::StrCat("builtin_model: ", builtin.status().message()));
    }
    config = *std::move(builtin);
  }
  const std::string file_name = r.file_name().empty() ? "calibration.yaml" : r.file_name();
  absl::StatusOr<formats::ShadowCalibrationFile> file =
      formats::ParseShadowCalibration(r.content(), file_name);
  if (!file.ok()) return file.status();
  absl::StatusOr<formats::ShadowImportSummary> summary =
      formats::ImportShadowCalibration(*file, ImportOptions(r), config);
  if (!summary.ok()) return summary.status();

  v1::ImportManualCalibrationResponse response;
  *response.mutable_config() = std::move(config);
  for (const std::string& s : summary->imported) response.add_imported(s);
  for (const std::string& s : summary->kept_existing) response.add_kept_existing(s);
  for (const std::string& s : summary->skipped) response.add_skipped(s);
  for (const formats::ShadowRepair& repair : summary->repairs) {
    response.add_repairs(formats::FormatRepair(repair));
  }
  for (const std::string& s : summary->warnings) response.add_warnings(s);
  return response;
}

grpc::Status CalibServiceImpl::ImportManualCalibration(
    grpc::ServerContext* context, const v1::ImportManualCalibrationRequest* request,
    v1::ImportManualCalibrationResponse* response) {
  absl::StatusOr<v1::ImportManualCalibrationResponse> r =
      DoImportManualCalibration(context, *request);
  if (!r.ok()) return ToGrpcStatus(r.status());
  *response = *std::move(r);
  return grpc::Status::OK;
}

}  // namespace calib::server
