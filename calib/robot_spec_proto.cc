#include "calib/robot_spec_proto.h"

#include <google/protobuf/util/json_util.h>

#include "absl/strings/str_format.h"
#include "calib/model.h"

namespace calib {
namespace {

Eigen::Vector3d ToVector(const google::protobuf::RepeatedField<double>& values) {
  if (values.size() != 3) return Eigen::Vector3d::Zero();
  return Eigen::Vector3d(values[0], values[1], values[2]);
}

void FromVector(const Eigen::Vector3d& v, google::protobuf::RepeatedField<double>* out) {
  out->Clear();
  for (int i = 0; i < 3; ++i) out->Add(v[i]);
}

}  // namespace

absl::StatusOr<RobotSpec> RobotSpecFromProto(const v1::RobotConfig& config) {
  RobotSpec spec;
  for (const auto& s : config.sensors()) {
    SensorSpec& sensor = spec.sensors.emplace_back();
    sensor.joint = s.joint();
    sensor.kind = s.kind() == v1::HALL ? SensorKind::kHall : SensorKind::kPotentiometer;
    for (const auto& p : s.manual_calibration()) {
      sensor.manual_calibration.push_back({p.raw(), p.angle_deg()});
    }
  }
  for (const auto& e : config.extensions()) {
    spec.extensions.push_back(
        {e.name(), e.body(), ToVector(e.base_m()), ToVector(e.tip_m()), e.tip_sigma_m()});
  }
  for (const auto& m : config.markers()) {
    MarkerSpec& marker = spec.markers.emplace_back();
    marker.id = m.id();
    marker.position_sigma_m = m.position_sigma_m();
    marker.extension = m.extension();
    if (m.extension().empty()) {
      marker.body = m.body();
      marker.position_m = ToVector(m.position_m());
      continue;
    }
    // An extension-tip marker sits on the machined tip.
    const int e = spec.ExtensionIndex(m.extension());
    if (e < 0) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "marker \"%s\": no extension named \"%s\"", m.id(), m.extension()));
    }
    marker.body = spec.extensions[e].body;
    marker.position_m = spec.extensions[e].tip_m;
    if (marker.position_sigma_m <= 0) marker.position_sigma_m = spec.extensions[e].tip_sigma_m;
  }
  for (const auto& f : config.fingertips()) {
    spec.fingertips.push_back({f.name(), f.body(), ToVector(f.position_m()), f.radius_m()});
  }
  spec.model_tolerance.axis_tilt_sigma_rad =
      config.model_tolerance().axis_tilt_sigma_deg() * 3.14159265358979323846 / 180;
  spec.model_tolerance.link_position_sigma_m = 1e-3 * config.model_tolerance().link_position_sigma_mm();
  return spec;
}

v1::RobotConfig RobotSpecToProto(const RobotSpec& spec) {
  v1::RobotConfig config;
  for (const SensorSpec& s : spec.sensors) {
    auto* sensor = config.add_sensors();
    sensor->set_joint(s.joint);
    sensor->set_kind(s.kind == SensorKind::kHall ? v1::HALL : v1::POTENTIOMETER);
    for (const CalibrationPoint& p : s.manual_calibration) {
      auto* point = sensor->add_manual_calibration();
      point->set_raw(p.raw);
      point->set_angle_deg(p.angle_deg);
    }
  }
  for (const ExtensionSpec& e : spec.extensions) {
    auto* ext = config.add_extensions();
    ext->set_name(e.name);
    ext->set_body(e.body);
    FromVector(e.base_m, ext->mutable_base_m());
    FromVector(e.tip_m, ext->mutable_tip_m());
    ext->set_tip_sigma_m(e.tip_sigma_m);
  }
  for (const MarkerSpec& m : spec.markers) {
    auto* marker = config.add_markers();
    marker->set_id(m.id);
    marker->set_position_sigma_m(m.position_sigma_m);
    if (!m.extension.empty()) {
      marker->set_extension(m.extension);
      continue;
    }
    marker->set_body(m.body);
    FromVector(m.position_m, marker->mutable_position_m());
  }
  for (const FingertipSpec& f : spec.fingertips) {
    auto* tip = config.add_fingertips();
    tip->set_name(f.name);
    tip->set_body(f.body);
    FromVector(f.position_m, tip->mutable_position_m());
    tip->set_radius_m(f.radius_m);
  }
  if (spec.model_tolerance.axis_tilt_sigma_rad > 0 || spec.model_tolerance.link_position_sigma_m > 0) {
    config.mutable_model_tolerance()->set_axis_tilt_sigma_deg(
        spec.model_tolerance.axis_tilt_sigma_rad * 180 / 3.14159265358979323846);
    config.mutable_model_tolerance()->set_link_position_sigma_mm(
        1e3 * spec.model_tolerance.link_position_sigma_m);
  }
  return config;
}

absl::StatusOr<v1::RobotConfig> RobotConfigFromJsonFile(const std::string& path) {
  absl::StatusOr<std::string> json = ReadFileToString(path);
  if (!json.ok()) return json.status();
  v1::RobotConfig config;
  auto parsed = google::protobuf::util::JsonStringToMessage(*json, &config);
  if (!parsed.ok()) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s: not a robot config: %s", path, std::string(parsed.message())));
  }
  return config;
}

absl::StatusOr<RobotSpec> RobotSpecFromJsonFile(const std::string& path) {
  absl::StatusOr<v1::RobotConfig> config = RobotConfigFromJsonFile(path);
  if (!config.ok()) return config.status();
  return RobotSpecFromProto(*config);
}

}  // namespace calib
