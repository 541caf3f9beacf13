// Loading a robot configuration (calib.v1.RobotConfig) from a JSON or YAML
// file, for `calibctl robot create --config FILE`.
//
// Both formats use the proto field names of calib/v1/robot.proto (JSON camel
// case names are accepted too); unknown fields are errors. Example YAML:
//
//   sensors:
//     - joint: FFJ3
//       kind: HALL
//       manual_calibration:
//         - {raw: 1200, angle_deg: 0}
//         - {raw: 2900, angle_deg: 90}
//   markers:
//     - id: "12"            # quote ids that look like numbers
//       body: ffdistal
//       position_m: [0.0, -0.008, 0.012]
//       position_sigma_m: 0.001
//
// YAML becomes JSON by these rules: plain (unquoted) scalars that parse as
// numbers become numbers, true/false become booleans, null/~ become null, and
// everything else, in particular every quoted scalar, becomes a string. So a
// marker id written `id: 12` is the number 12, which a string field refuses:
// the loader then names the line and says to quote it (`id: "12"`).
//
// The format follows the extension (.json; .yaml or .yml); other files are
// read as JSON when their first non-blank character is '{', else as YAML.
// Errors are INVALID_ARGUMENT naming the file (and for YAML the line), or
// NOT_FOUND when the file does not exist.
//
// Example:
//   absl::StatusOr<calib::v1::RobotConfig> config = LoadRobotConfig("hand.yaml");
//   if (!config.ok()) return config.status();
#ifndef CALIB_CLIENT_CONFIG_FILE_H_
#define CALIB_CLIENT_CONFIG_FILE_H_

#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "calib/v1/robot.pb.h"

namespace calib::client {

enum class ConfigFormat { kJson, kYaml };

// Reads `path` and parses it as a RobotConfig.
absl::StatusOr<calib::v1::RobotConfig> LoadRobotConfig(const std::string& path);

// Parses config text; `file_name` only appears in error messages.
absl::StatusOr<calib::v1::RobotConfig> ParseRobotConfig(absl::string_view text, ConfigFormat format,
                                                        absl::string_view file_name);

// Sets `robot`'s model to the MJCF file `path` with every file it refers to
// (calib::GatherModelBundle: includes, meshes, textures, height fields,
// skins, resolved as MuJoCo 2.2 does), checked against the server's default
// bundle limits before anything is sent. Errors start with "--mjcf <path>: "
// and list every missing or refused reference at once.
absl::Status SetMjcfModel(const std::string& path, calib::v1::Robot* robot);

// Converts a YAML document to JSON text by the rules above, without looking
// at any schema. Errors name `file_name` and the line.
absl::StatusOr<std::string> YamlToJson(absl::string_view yaml, absl::string_view file_name);

}  // namespace calib::client

#endif  // CALIB_CLIENT_CONFIG_FILE_H_
