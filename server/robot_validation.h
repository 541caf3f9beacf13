// Checks a robot config (sensors, markers, extensions, fingertips) against its
// kinematic model before the server stores it, so that calibration jobs never
// meet a config they cannot use.
//
// Rules (config order; "finite" excludes NaN and infinities):
//  * sensors: at least one. Each names an existing hinge or slide joint, no
//    joint twice, kind set to a known SensorKind. manual_calibration has >= 2
//    points, raw and angle_deg finite, raw in 0..65535 and distinct, and the
//    angle strictly monotonic (increasing or decreasing) when the points are
//    sorted by raw. Table angles are not checked against the joint range:
//    jigs and the driver may legitimately extrapolate past it.
//  * markers: at least 3. id non-empty and unique. Either body (a body of the
//    model) with position_m (3 finite values) and position_sigma_m finite and
//    > 0, or extension (a name in config.extensions) with body and position_m
//    empty and position_sigma_m finite and >= 0 (0 = use the extension's
//    tip_sigma_m).
//  * extensions: name non-empty, unique and not the name of a model body;
//    body exists; base_m and tip_m 3 finite values each, tip != base (more
//    than 1 nm apart); tip_sigma_m finite and > 0.
//  * fingertips: name non-empty and unique; body exists; position_m 3 finite
//    values; radius_m finite and >= 0.
//  * upload bounds (robot.proto gives each default): a sensor's raw_range,
//    when set, finite with min < max; mocap_workspace.center_m empty or 3
//    finite values, radius_m finite and >= 0 (0 = default); timestamp_bounds,
//    when set, finite with min_s < max_s.
//
// Every problem found is reported, not just the first, so one round trip is
// enough to fix a config: the message lists them in config order joined with
// "; ", up to kMaxReportedProblems and then "(and N more problems)". Each
// names the entry and the rule, e.g.
//   config.sensors[3] (joint "FFJ9"): no such joint in the model
//   config.sensors[5] (joint "FFJ1").manual_calibration: not monotonic: angle
//     goes 0 -> 22.5 -> 10 deg as raw increases (raw 195 -> 689 -> 1484)
//   config.markers[2] (id "ff_tip"): position_m has 2 values; need 3
//
// Example:
//   absl::StatusOr<calib::Model> model = calib::Model::FromFile(path);
//   if (!model.ok()) return model.status();
//   if (absl::Status s = ValidateRobotConfig(robot.config(), *model); !s.ok()) return s;
#ifndef CALIB_SERVER_ROBOT_VALIDATION_H_
#define CALIB_SERVER_ROBOT_VALIDATION_H_

#include "absl/status/status.h"
#include "calib/model.h"
#include "calib/v1/robot.pb.h"

namespace calib::server {

// Most problems listed in one status message.
inline constexpr int kMaxReportedProblems = 10;

// OK if `config` satisfies every rule above against `model`; otherwise
// INVALID_ARGUMENT naming each offending entry and rule.
absl::Status ValidateRobotConfig(const calib::v1::RobotConfig& config, const calib::Model& model);

}  // namespace calib::server

#endif  // CALIB_SERVER_ROBOT_VALIDATION_H_
