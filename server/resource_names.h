// Parsing and checking of resource names and ids (Google API design guide):
// `robots/{robot}` and `robots/{robot}/sessions/{session}`.
//
// Example:
//   absl::StatusOr<SessionName> name = ParseSessionName("robots/hand-1/sessions/s1", "name");
//   // name->robot_id == "hand-1", name->session_id == "s1"
#ifndef CALIB_SERVER_RESOURCE_NAMES_H_
#define CALIB_SERVER_RESOURCE_NAMES_H_

#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace calib::server {

struct SessionName {
  std::string robot_id;
  std::string session_id;
};

// OK when `id` is 1-63 chars of [a-z0-9-], starts with a letter and does not
// end with '-'; INVALID_ARGUMENT naming `field` otherwise.
absl::Status ValidateId(absl::string_view id, absl::string_view field);

// "robots/{robot}" -> robot id. `field` names the request field in errors.
absl::StatusOr<std::string> ParseRobotName(absl::string_view name, absl::string_view field);
absl::StatusOr<SessionName> ParseSessionName(absl::string_view name, absl::string_view field);

// "robots/{robot}/calibrations/{calibration}".
struct CalibrationName {
  std::string robot_id;
  std::string calibration_id;
};
absl::StatusOr<CalibrationName> ParseCalibrationName(absl::string_view name,
                                                     absl::string_view field);

std::string RobotName(absl::string_view robot_id);
std::string CalibrationResourceName(absl::string_view robot_id, absl::string_view calibration_id);
std::string SessionResourceName(absl::string_view robot_id, absl::string_view session_id);

// Page tokens are opaque to clients: they encode the last id returned.
std::string EncodePageToken(absl::string_view last_id);
absl::StatusOr<std::string> DecodePageToken(absl::string_view token);

// page_size 0 -> 50; above 1000 -> 1000; negative -> INVALID_ARGUMENT.
absl::StatusOr<int> NormalizePageSize(int page_size);

// A fresh id for resources created without one: "<prefix>-<12 hex>".
std::string GenerateId(absl::string_view prefix);

}  // namespace calib::server

#endif  // CALIB_SERVER_RESOURCE_NAMES_H_
