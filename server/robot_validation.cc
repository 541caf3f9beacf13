#include "server/robot_validation.h"

#include <algorithm>
#include <cmath>
#include <tuple>
#include <numeric>
#include <string>
#include <utility>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "server/resource_names.h"

namespace calib::server {
namespace {

using ::google::protobuf::RepeatedField;
using ::google::protobuf::RepeatedPtrField;
using v1::CalibrationPoint;
using v1::RobotConfig;

// Raw counts are 12-bit on Shadow hands; 16 bits leaves room for other ADCs.
constexpr double kMaxRaw = 65535;
constexpr int kMinMarkers = 3;
constexpr int kMinTablePoints = 2;
// Extension tip and base closer than this are the same point.
constexpr double kMinRodLengthM = 1e-9;

// Collects problems in the order found and renders them as one status.
class Problems {
 public:
  void Add(std::string problem) {
    if (static_cast<int>(listed_.size()) < kMaxReportedProblems) {
      listed_.push_back(std::move(problem));
    }
    ++total_;
  }

  absl::Status ToStatus() const {
    if (total_ == 0) return absl::OkStatus();
    std::string message = absl::StrJoin(listed_, "; ");
    if (total_ > static_cast<int>(listed_.size())) {
      absl::StrAppend(&message, " (and ", total_ - listed_.size(), " more problems)");
    }
    return absl::InvalidArgumentError(message);
  }

 private:
  std::vector<std::string> listed_;
  int total_ = 0;
};

// Marker ids, extension and fingertip names become MJCF names of the elements
// ComposeModel adds; the XML attribute would end at a NUL and the compiled
// model would lose the element (found by server/fuzz/robot_config_fuzzer.cc).
bool HasNul(const std::string& name) { return name.find('\0') != std::string::npos; }

// `config.<field>[i] (<key> "<value>")`, or without the parenthesis when the
// key is empty.
std::string Label(const char* field, int index, const char* key, const std::string& value) {
  std::string label = absl::StrCat("config.", field, "[", index, "]");
  if (!value.empty()) absl::StrAppend(&label, " (", key, " ", QuoteForError(value), ")");
  return label;
}

const char* JointTypeName(JointType type) {
  switch (type) {
    case JointType::kFree:
      return "free";
    case JointType::kBall:
      return "ball";
    case JointType::kSlide:
      return "slide";
    case JointType::kHinge:
      return "hinge";
  }
  return "unknown";
}

// Index of the first entry with each name, for "already used by" messages.
template <typename Entry, typename NameFn>
absl::flat_hash_map<std::string, int> FirstIndexByName(const RepeatedPtrField<Entry>& entries,
                                                       NameFn name_of) {
  absl::flat_hash_map<std::string, int> first;
  for (int i = 0; i < entries.size(); ++i) first.emplace(name_of(entries[i]), i);
  return first;
}

// Checks a 3-vector field; reports under `label`: `<field> has N values...`.
void CheckVec3(const RepeatedField<double>& values, const std::string& label, const char* field,
               Problems& problems) {
  if (values.size() != 3) {
    problems.Add(absl::StrCat(label, ": ", field, " has ", values.size(), " values; need 3"));
    return;
  }
  for (int k = 0; k < 3; ++k) {
    if (!std::isfinite(values[k])) {
      problems.Add(absl::StrCat(label, ": ", field, "[", k, "] is not finite (", values[k], ")"));
    }
  }
}

void CheckBody(const std::string& body, const std::string& label, const Model& model,
               Problems& problems) {
  if (body.empty()) {
    problems.Add(absl::StrCat(label, ": body is empty"));
  } else if (!model.BodyId(body).has_value()) {
    problems.Add(absl::StrCat(label, ": no body ", QuoteForError(body), " in the model"));
  }
}

// The manual table: per-point checks first; the ordering checks only make
// sense once every point is a usable number.
void CheckTable(const RepeatedPtrField<CalibrationPoint>& points, const std::string& label,
                Problems& problems) {
  const std::string table = absl::StrCat(label, ".manual_calibration");
  if (points.size() < kMinTablePoints) {
    problems.Add(absl::StrCat(table, ": has ", points.size(), " point",
                              points.size() == 1 ? "" : "s", "; need at least ", kMinTablePoints));
    return;
  }
  bool usable = true;
  for (int k = 0; k < points.size(); ++k) {
    const CalibrationPoint& p = points[k];
    const std::string point = absl::StrCat(table, "[", k, "]");
    if (!std::isfinite(p.raw())) {
      problems.Add(absl::StrCat(point, ": raw is not finite (", p.raw(), ")"));
      usable = false;
    } else if (p.raw() < 0 || p.raw() > kMaxRaw) {
      problems.Add(absl::StrCat(point, ": raw ", p.raw(), " is outside 0..", kMaxRaw));
      usable = false;
    }
    if (!std::isfinite(p.angle_deg())) {
      problems.Add(absl::StrCat(point, ": angle_deg is not finite (", p.angle_deg(), ")"));
      usable = false;
    }
  }
  if (!usable) return;

  // Sort point indices by raw (stable, so messages cite the points in order).
  std::vector<int> order(points.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(),
                   [&](int a, int b) { return points[a].raw() < points[b].raw(); });
  for (size_t i = 1; i < order.size(); ++i) {
    const CalibrationPoint& prev = points[order[i - 1]];
    const CalibrationPoint& cur = points[order[i]];
    if (prev.raw() == cur.raw()) {
      problems.Add(absl::StrCat(table, ": raw ", cur.raw(), " appears more than once ([",
                                order[i - 1], "] and [", order[i],
                                "]); raw values must be distinct"));
      return;
    }
  }

  // Strictly monotonic: every step has the sign of the first step.
  const double first_step = points[order[1]].angle_deg() - points[order[0]].angle_deg();
  for (size_t i = 1; i < order.size(); ++i) {
    const CalibrationPoint& prev = points[order[i - 1]];
    const CalibrationPoint& cur = points[order[i]];
    const double step = cur.angle_deg() - prev.angle_deg();
    if (step == 0) {
      problems.Add(absl::StrCat(table, ": not strictly monotonic: angle stays at ", cur.angle_deg(),
                                " deg from raw ", prev.raw(), " to raw ", cur.raw()));
      return;
    }
    if ((step > 0) != (first_step > 0)) {
      // i >= 2 here: the first step defines the direction.
      const CalibrationPoint& before = points[order[i - 2]];
      problems.Add(absl::StrCat(table, ": not monotonic: angle goes ", before.angle_deg(), " -> ",
                                prev.angle_deg(), " -> ", cur.angle_deg(),
                                " deg as raw increases (raw ", before.raw(), " -> ", prev.raw(),
                                " -> ", cur.raw(), ")"));
      return;
    }
  }
}

void CheckSensors(const RobotConfig& config, const Model& model, Problems& problems) {
  if (config.sensors_size() == 0) {
    problems.Add("config.sensors: at least one sensor is required");
    return;
  }
  absl::flat_hash_map<std::string, int> first_by_joint;
  for (int i = 0; i < config.sensors_size(); ++i) {
    const v1::JointSensor& sensor = config.sensors(i);
    const std::string label = Label("sensors", i, "joint", sensor.joint());
    if (sensor.joint().empty()) {
      problems.Add(absl::StrCat(label, ": joint is empty"));
    } else if (std::optional<int> joint = model.JointId(sensor.joint()); !joint.has_value()) {
      problems.Add(absl::StrCat(label, ": no such joint in the model"));
    } else if (JointType type = model.GetJointType(*joint);
               type != JointType::kHinge && type != JointType::kSlide) {
      problems.Add(absl::StrCat(label, ": joint is a ", JointTypeName(type),
                                " joint; only hinge and slide joints can be calibrated"));
    }
    if (!sensor.joint().empty()) {
      auto [it, inserted] = first_by_joint.emplace(sensor.joint(), i);
      if (!inserted) {
        problems.Add(
            absl::StrCat(label, ": joint already listed in config.sensors[", it->second, "]"));
      }
    }
    if (sensor.kind() == v1::SENSOR_KIND_UNSPECIFIED) {
      problems.Add(
          absl::StrCat(label, ".kind: sensor kind is unspecified; set POTENTIOMETER or HALL"));
    } else if (!v1::SensorKind_IsValid(sensor.kind())) {
      problems.Add(absl::StrCat(label, ".kind: unknown sensor kind ", sensor.kind()));
    }
    CheckTable(sensor.manual_calibration(), label, problems);
    if (sensor.has_raw_range()) {
      const double lo = sensor.raw_range().min(), hi = sensor.raw_range().max();
      if (!std::isfinite(lo) || !std::isfinite(hi) || !(lo < hi)) {
        problems.Add(absl::StrCat(label, ".raw_range: min ", lo, ", max ", hi,
                                  "; need finite values with min < max (unset: 0..4095)"));
      }
    }
  }
}

void CheckMarkers(const RobotConfig& config, const Model& model, Problems& problems) {
  if (config.markers_size() < kMinMarkers) {
    problems.Add(absl::StrCat("config.markers: has ", config.markers_size(),
                              config.markers_size() == 1 ? " marker" : " markers",
                              "; need at least ", kMinMarkers));
  }
  const auto extension_index = FirstIndexByName(
      config.extensions(), [](const v1::Extension& e) -> const std::string& { return e.name(); });
  absl::flat_hash_map<std::string, int> first_by_id;
  absl::flat_hash_map<std::string, int> first_by_label;
  absl::flat_hash_map<int, int> first_by_index;
  for (int i = 0; i < config.markers_size(); ++i) {
    const v1::Marker& marker = config.markers(i);
    const std::string label = Label("markers", i, "id", marker.id());
    if (marker.id().empty()) {
      problems.Add(absl::StrCat(label, ": id is empty"));
    } else if (HasNul(marker.id())) {
      problems.Add(absl::StrCat(label, ": id contains a NUL character"));
    } else if (auto [it, inserted] = first_by_id.emplace(marker.id(), i); !inserted) {
      problems.Add(absl::StrCat(label, ": id already used by config.markers[", it->second, "]"));
    }
    // The C3D marker map: two markers on one point would duplicate a track.
    if (marker.mocap_index() < 0) {
      problems.Add(absl::StrCat(label, ": mocap_index is ", marker.mocap_index(),
                                "; need a 1-based C3D point number, or 0 for none"));
    } else if (marker.mocap_index() > 0) {
      if (auto [it, inserted] = first_by_index.emplace(marker.mocap_index(), i); !inserted) {
        problems.Add(absl::StrCat(label, ": mocap_index ", marker.mocap_index(),
                                  " already used by config.markers[", it->second, "]"));
      }
    }
    if (!marker.mocap_label().empty()) {
      if (auto [it, inserted] = first_by_label.emplace(marker.mocap_label(), i); !inserted) {
        problems.Add(absl::StrCat(label, ": mocap_label ", QuoteForError(marker.mocap_label()),
                                  " already used by config.markers[", it->second, "]"));
      }
    }
    const double sigma = marker.position_sigma_m();

    // On an extension: the position is the extension's tip.
    if (!marker.extension().empty()) {
      if (!marker.body().empty()) {
        problems.Add(absl::StrCat(label, ": sets both body and extension; a marker on an extension",
                                  " sits on its tip, so leave body and position_m empty"));
      }
      if (marker.position_m_size() != 0) {
        problems.Add(absl::StrCat(label, ": position_m has ", marker.position_m_size(),
                                  " values but the marker is on extension ",
                                  QuoteForError(marker.extension()), "; leave it empty"));
      }
      if (!extension_index.contains(marker.extension())) {
        problems.Add(absl::StrCat(label, ": no extension named ", QuoteForError(marker.extension()),
                                  " in config.extensions"));
      }
      if (!std::isfinite(sigma) || sigma < 0) {
        problems.Add(absl::StrCat(label, ": position_sigma_m is ", sigma,
                                  "; need a finite value >= 0 (0 = the extension's tip_sigma_m)"));
      }
      continue;
    }

    // On a body: a hand-measured position and its uncertainty.
    if (marker.body().empty()) {
      problems.Add(absl::StrCat(label, ": body is empty; set body and position_m, or extension"));
    } else {
      CheckBody(marker.body(), label, model, problems);
    }
    CheckVec3(marker.position_m(), label, "position_m", problems);
    if (!std::isfinite(sigma) || sigma <= 0) {
      problems.Add(
          absl::StrCat(label, ": position_sigma_m is ", sigma, "; need a finite value > 0"));
    }
  }
}

void CheckExtensions(const RobotConfig& config, const Model& model, Problems& problems) {
  absl::flat_hash_map<std::string, int> first_by_name;
  for (int i = 0; i < config.extensions_size(); ++i) {
    const v1::Extension& extension = config.extensions(i);
    const std::string label = Label("extensions", i, "name", extension.name());
    if (extension.name().empty()) {
      problems.Add(absl::StrCat(label, ": name is empty"));
    } else if (HasNul(extension.name())) {
      problems.Add(absl::StrCat(label, ": name contains a NUL character"));
    } else if (auto [it, inserted] = first_by_name.emplace(extension.name(), i); !inserted) {
      problems.Add(
          absl::StrCat(label, ": name already used by config.extensions[", it->second, "]"));
    } else if (model.BodyId(extension.name()).has_value()) {
      // Sites built from extensions would clash with the body's own names.
      problems.Add(absl::StrCat(label, ": name is also a body of the model; extension names must",
                                " differ from body names"));
    }
    CheckBody(extension.body(), label, model, problems);
    CheckVec3(extension.base_m(), label, "base_m", problems);
    CheckVec3(extension.tip_m(), label, "tip_m", problems);
    if (extension.base_m_size() == 3 && extension.tip_m_size() == 3) {
      const double length_m = std::hypot(extension.tip_m(0) - extension.base_m(0),
                                         extension.tip_m(1) - extension.base_m(1),
                                         extension.tip_m(2) - extension.base_m(2));
      if (length_m < kMinRodLengthM) {
        problems.Add(absl::StrCat(label, ": tip_m equals base_m; the extension has no length"));
      }
    }
    const double sigma = extension.tip_sigma_m();
    if (!std::isfinite(sigma) || sigma <= 0) {
      problems.Add(absl::StrCat(label, ": tip_sigma_m is ", sigma, "; need a finite value > 0"));
    }
  }
}

void CheckFingertips(const RobotConfig& config, const Model& model, Problems& problems) {
  absl::flat_hash_map<std::string, int> first_by_name;
  for (int i = 0; i < config.fingertips_size(); ++i) {
    const v1::Fingertip& fingertip = config.fingertips(i);
    const std::string label = Label("fingertips", i, "name", fingertip.name());
    if (fingertip.name().empty()) {
      problems.Add(absl::StrCat(label, ": name is empty"));
    } else if (HasNul(fingertip.name())) {
      problems.Add(absl::StrCat(label, ": name contains a NUL character"));
    } else if (auto [it, inserted] = first_by_name.emplace(fingertip.name(), i); !inserted) {
      problems.Add(
          absl::StrCat(label, ": name already used by config.fingertips[", it->second, "]"));
    }
    CheckBody(fingertip.body(), label, model, problems);
    CheckVec3(fingertip.position_m(), label, "position_m", problems);
    const double radius = fingertip.radius_m();
    if (!std::isfinite(radius) || radius < 0) {
      problems.Add(absl::StrCat(label, ": radius_m is ", radius, "; need a finite value >= 0"));
    }
  }
}

// The upload bounds: the workspace ball and the clock range.
void CheckInputBounds(const RobotConfig& config, Problems& problems) {
  const v1::MocapWorkspace& workspace = config.mocap_workspace();
  if (workspace.center_m_size() != 0) {
    CheckVec3(workspace.center_m(), "config.mocap_workspace", "center_m", problems);
  }
  const double radius_m = workspace.radius_m();
  if (!std::isfinite(radius_m) || radius_m < 0) {
    problems.Add(absl::StrCat("config.mocap_workspace: radius_m is ", radius_m,
                              "; need a finite value > 0 (0 = the default 10 m)"));
  }
  for (auto [field, value, max] :
       {std::tuple<const char*, double, double>{"axis_tilt_sigma_deg",
                                                config.model_tolerance().axis_tilt_sigma_deg(), 10},
        {"link_position_sigma_mm", config.model_tolerance().link_position_sigma_mm(), 10}}) {
    if (!std::isfinite(value) || value < 0 || value > max) {
      problems.Add(absl::StrCat("config.model_tolerance: ", field, " is ", value,
                                "; need a value in [0, ", max, "] (0 = the default)"));
    }
  }
  if (config.has_timestamp_bounds()) {
    const double lo = config.timestamp_bounds().min_s(), hi = config.timestamp_bounds().max_s();
    if (!std::isfinite(lo) || !std::isfinite(hi) || !(lo < hi)) {
      problems.Add(absl::StrCat("config.timestamp_bounds: min_s ", lo, ", max_s ", hi,
                                "; need finite values with min_s < max_s (unset: -60..86400)"));
    }
  }
}

}  // namespace

absl::Status ValidateRobotConfig(const RobotConfig& config, const Model& model) {
  Problems problems;
  CheckSensors(config, model, problems);
  CheckMarkers(config, model, problems);
  CheckExtensions(config, model, problems);
  CheckFingertips(config, model, problems);
  CheckInputBounds(config, problems);
  return problems.ToStatus();
}

}  // namespace calib::server
