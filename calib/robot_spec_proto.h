// Conversion between the wire's calib.v1.RobotConfig and the engine's
// RobotSpec, and loading a robot config file (protobuf JSON mapping, as in
// models/<name>/robot.json).
//
// The engine proper never includes protobuf headers; this adapter is the one
// place that knows both (it links the message classes only, no gRPC).
//
// Example:
//   absl::StatusOr<RobotSpec> spec = RobotSpecFromJsonFile("models/shadow_hand/robot.json");
#ifndef CALIB_CALIB_ROBOT_SPEC_PROTO_H_
#define CALIB_CALIB_ROBOT_SPEC_PROTO_H_

#include <string>

#include "absl/status/statusor.h"
#include "calib/robot_spec.h"
#include "calib/v1/robot.pb.h"

namespace calib {

// Extension-tip markers get their extension's body and tip (and its
// tip_sigma_m when the marker's own sigma is 0). The config must already be
// valid (server/robot_validation.h); an extension a marker names that does
// not exist is INVALID_ARGUMENT.
absl::StatusOr<RobotSpec> RobotSpecFromProto(const v1::RobotConfig& config);

v1::RobotConfig RobotSpecToProto(const RobotSpec& spec);

// Reads a calib.v1.RobotConfig in protobuf JSON and converts it. Errors name
// the file.
absl::StatusOr<v1::RobotConfig> RobotConfigFromJsonFile(const std::string& path);
absl::StatusOr<RobotSpec> RobotSpecFromJsonFile(const std::string& path);

}  // namespace calib

#endif  // CALIB_CALIB_ROBOT_SPEC_PROTO_H_
