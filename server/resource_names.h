// Parsing and checking of resource names and ids (Google API design guide):
// `robots/{robot}` and `robots/{robot}/sessions/{session}`.
//
// Example:
//   absl::StatusOr<SessionName> name = ParseSessionName("robots/hand-1/sessions/s1", "name");
//   // name->robot_id == "hand-1", name->session_id == "s1"
#ifndef CALIB_SERVER_RESOURCE_NAMES_H_
#define CALIB_SERVER_RESOURCE_NAMES_H_

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace calib::server {

// Longest prefix of a user-supplied string echoed in an error, in bytes.
inline constexpr size_t kMaxEchoedBytes = 64;

// A user-supplied string (an id, a name, a token) for an error message:
// quoted, control characters escaped, UTF-8 kept as is, and cut after at most
// kMaxEchoedBytes bytes at a character boundary, with the full length, e.g.
//   "aaaaaaaa...a"... (8000 bytes)
// An error travels in gRPC metadata (8 KiB by default): echoing a huge id
// whole would make the client see RESOURCE_EXHAUSTED instead of the error.
std::string QuoteForError(absl::string_view value);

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

// Calibration ids no job may take: robots/{robot}/calibrations/manual names
// the robot's manual tables, .../active its active calibration.
inline constexpr absl::string_view kManualCalibrationId = "manual";
inline constexpr absl::string_view kActiveCalibrationId = "active";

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

// A List request's paging: its normalized size and the id the page starts
// after ("" for the first page).
struct PageRequest {
  int size = 0;
  std::string after_id;
};
absl::StatusOr<PageRequest> ParsePageRequest(int page_size, absl::string_view page_token);

// Adds the first page.size of `rows` through `add(row)` (an absl::Status)
// and returns the next page token, "" on the last page. `rows` is fetched
// with page.size + 1 rows: the extra one tells whether another page follows.
template <typename Row, typename AddFn>
absl::StatusOr<std::string> AddPage(const std::vector<Row>& rows, const PageRequest& page,
                                    AddFn add) {
  for (size_t i = 0; i < rows.size() && i < static_cast<size_t>(page.size); ++i) {
    if (absl::Status s = add(rows[i]); !s.ok()) return s;
  }
  if (rows.size() > static_cast<size_t>(page.size)) return EncodePageToken(rows[page.size - 1].id);
  return std::string();
}

// A fresh id for resources created without one: "<prefix>-<12 hex>".
std::string GenerateId(absl::string_view prefix);

}  // namespace calib::server

#endif  // CALIB_SERVER_RESOURCE_NAMES_H_
