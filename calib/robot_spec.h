// RobotSpec: everything the engine needs to know about a robot beyond its
// MJCF: which joints carry which sensor and their manual calibration, where
// the mocap markers sit, the kinematic extensions and the fingertips.
//
// It mirrors calib.v1.RobotConfig (proto/calib/v1/robot.proto) as plain C++,
// so the engine never depends on the wire format; calib/robot_spec_proto.h
// converts. Units: metres and radians inside the engine, except manual
// calibration tables, which keep the Shadow file's degrees.
//
// Example:
//   absl::StatusOr<RobotSpec> spec = RobotSpecFromJsonFile("models/shadow_hand/robot.json");
//   for (const MarkerSpec& m : spec->markers) ...
#ifndef CALIB_CALIB_ROBOT_SPEC_H_
#define CALIB_CALIB_ROBOT_SPEC_H_

#include <string>
#include <vector>

#include <Eigen/Core>

namespace calib {

enum class SensorKind { kPotentiometer, kHall };

// One row of a Shadow-style table: raw count -> angle in degrees.
struct CalibrationPoint {
  double raw = 0;
  double angle_deg = 0;
};

struct SensorSpec {
  std::string joint;  // MJCF joint name
  SensorKind kind = SensorKind::kPotentiometer;
  // Validated at robot creation: >= 2 points, distinct raw, monotonic angle.
  std::vector<CalibrationPoint> manual_calibration;
};

struct ExtensionSpec {
  std::string name;
  std::string body;  // body the rod is fixed to
  Eigen::Vector3d base_m = Eigen::Vector3d::Zero();  // in the body frame
  Eigen::Vector3d tip_m = Eigen::Vector3d::Zero();   // in the body frame
  double tip_sigma_m = 0;
};

struct MarkerSpec {
  std::string id;
  // The body the marker moves with and its measured position in that body's
  // frame. For a marker on an extension tip: the extension's body and tip.
  std::string body;
  Eigen::Vector3d position_m = Eigen::Vector3d::Zero();
  double position_sigma_m = 0;
  std::string extension;  // non-empty for an extension-tip marker
};

struct FingertipSpec {
  std::string name;
  std::string body;
  Eigen::Vector3d position_m = Eigen::Vector3d::Zero();
  double radius_m = 0;
};

// The robot config's model tolerance; 0 means the engine's default.
struct ModelToleranceSpec {
  double axis_tilt_sigma_rad = 0;
  double link_position_sigma_m = 0;
};

struct RobotSpec {
  std::vector<SensorSpec> sensors;
  std::vector<MarkerSpec> markers;
  std::vector<ExtensionSpec> extensions;
  std::vector<FingertipSpec> fingertips;
  ModelToleranceSpec model_tolerance;

  // Index lookups by name; -1 when absent.
  int SensorIndex(const std::string& joint) const;
  int MarkerIndex(const std::string& id) const;
  int ExtensionIndex(const std::string& name) const;
  int FingertipIndex(const std::string& name) const;
};

}  // namespace calib

#endif  // CALIB_CALIB_ROBOT_SPEC_H_
