#include "calib/compose.h"

#include <unistd.h>

#include <atomic>
#include <deque>
#include <cctype>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <optional>
#include <string_view>
#include <utility>

#include "absl/container/flat_hash_map.h"
#include "absl/container/flat_hash_set.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "calib/check.h"
#include "calib/compose_internal.h"
#include "tinyxml2.h"


namespace calib {
namespace {

using compose_internal::CollectElements;
using compose_internal::Composer;
using compose_internal::ForEachElement;
using compose_internal::Origin;
using compose_internal::ToAbsl;
using compose_internal::XMLDocument;
using compose_internal::XMLElement;

std::string Vec3(const Eigen::Vector3d& v) {
  return absl::StrFormat("%.17g %.17g %.17g", v.x(), v.y(), v.z());
}

}  // namespace

namespace compose_internal {

absl::Status Composer::AddSpecElements(const RobotSpec& spec) {
  XMLElement* root = doc_.RootElement();
  absl::flat_hash_map<std::string, XMLElement*> bodies;
  for (XMLElement* worldbody : CollectElements(root, "worldbody")) {
    bodies.emplace("world", worldbody);
    for (XMLElement* body : CollectElements(worldbody, "body")) {
      if (const char* name = body->Attribute("name"); name != nullptr) bodies.emplace(name, body);
    }
  }
  auto find_body = [&](const std::string& what,
                       const std::string& body) -> absl::StatusOr<XMLElement*> {
    auto it = bodies.find(body);
    if (it == bodies.end()) {
      return absl::InvalidArgumentError(absl::StrCat("robot config: ", what, " names body \"", body,
                                                     "\", which the MJCF (", source_,
                                                     ") does not have"));
    }
    return it->second;
  };
  auto add_site = [&](XMLElement* body, const std::string& name, const Eigen::Vector3d& pos,
                      const char* rgba) {
    XMLElement* site = doc_.NewElement("site");
    site->SetAttribute("name", name.c_str());
    site->SetAttribute("pos", Vec3(pos).c_str());
    site->SetAttribute("type", "sphere");
    site->SetAttribute("size", "0.003");
    site->SetAttribute("rgba", rgba);
    body->InsertEndChild(site);
  };
  for (const MarkerSpec& m : spec.markers) {
    absl::StatusOr<XMLElement*> body = find_body(absl::StrCat("marker \"", m.id, "\""), m.body);
    if (!body.ok()) return body.status();
    add_site(*body, MarkerSiteName(m.id), m.position_m, "0.1 0.9 0.1 1");
  }
  for (const ExtensionSpec& x : spec.extensions) {
    absl::StatusOr<XMLElement*> body =
        find_body(absl::StrCat("extension \"", x.name, "\""), x.body);
    if (!body.ok()) return body.status();
    XMLElement* ext = doc_.NewElement("body");
    ext->SetAttribute("name", ExtensionBodyName(x.name).c_str());
    XMLElement* geom = doc_.NewElement("geom");
    // A zero-length capsule does not compile; a sphere at the tip stands in.
    if ((x.tip_m - x.base_m).norm() > 1e-9) {
      geom->SetAttribute("type", "capsule");
      geom->SetAttribute("fromto", absl::StrCat(Vec3(x.base_m), " ", Vec3(x.tip_m)).c_str());
    } else {
      geom->SetAttribute("type", "sphere");
      geom->SetAttribute("pos", Vec3(x.tip_m).c_str());
    }
    geom->SetAttribute("size", absl::StrFormat("%.17g", options_.extension_radius_m).c_str());
    geom->SetAttribute("mass", absl::StrFormat("%.17g", options_.extension_mass_kg).c_str());
    geom->SetAttribute("contype", 0);
    geom->SetAttribute("conaffinity", 0);
    geom->SetAttribute("rgba", "0.9 0.7 0.1 1");
    ext->InsertEndChild(geom);
    add_site(ext, ExtensionTipSiteName(x.name), x.tip_m, "0.9 0.5 0.1 1");
    (*body)->InsertEndChild(ext);
  }
  for (const FingertipSpec& f : spec.fingertips) {
    absl::StatusOr<XMLElement*> body =
        find_body(absl::StrCat("fingertip \"", f.name, "\""), f.body);
    if (!body.ok()) return body.status();
    add_site(*body, FingertipSiteName(f.name), f.position_m, "0.2 0.4 0.9 1");
  }
  return absl::OkStatus();
}

// Model's messages read "<label>: ... line N"; N counts lines of the printed
// composed document. Re-parsing it and walking it in step with doc_ finds the
// element at that line, and from it the line in the user's file.
std::string Composer::MapLoadError(const std::string& message, const std::string& printed) const {
  // MuJoCo writes "line 12" (parser) or "line = 12" (compiler).
  const size_t at = message.rfind("line");
  if (at == std::string::npos) return absl::StrCat(source_, ": ", message);
  size_t begin = at + 4;
  while (begin < message.size() && (message[begin] == ' ' || message[begin] == '=')) ++begin;
  size_t end = begin;
  while (end < message.size() && std::isdigit(static_cast<unsigned char>(message[end]))) ++end;
  int printed_line = 0;
  if (!absl::SimpleAtoi(absl::string_view(message).substr(begin, end - begin), &printed_line)) {
    return absl::StrCat(source_, ": ", message);
  }
  XMLDocument reparsed;
  if (reparsed.Parse(printed.data(), printed.size()) != tinyxml2::XML_SUCCESS) {
    return absl::StrCat(source_, ": ", message);
  }
  std::vector<const XMLElement*> mine, theirs;
  std::function<void(const XMLElement*, std::vector<const XMLElement*>*)> walk =
      [&](const XMLElement* e, std::vector<const XMLElement*>* out) {
        out->push_back(e);
        for (const XMLElement* c = e->FirstChildElement(); c != nullptr;
             c = c->NextSiblingElement())
          walk(c, out);
      };
  walk(doc_.RootElement(), &mine);
  walk(reparsed.RootElement(), &theirs);
  for (size_t i = 0; i < theirs.size() && i < mine.size(); ++i) {
    if (theirs[i]->GetLineNum() == printed_line) {
      std::string rest = message.substr(0, at);
      while (!rest.empty() && (rest.back() == ' ' || rest.back() == ',')) rest.pop_back();
      return absl::StrCat(Where(mine[i]), ": ", rest);
    }
  }
  return absl::StrCat(source_, ": ", message);
}

absl::StatusOr<Model> Composer::Load() {
  const std::string printed = Print();
  absl::StatusOr<Model> model = absl::UnknownError("not loaded");
  std::string label;
  if (files_) {
    label = source_;
    model = Model::FromXmlStringWithAssets(printed, label, options_.mjcf_limits, assets_);
  } else if (!has_file_references_) {
    label = source_;  // the compiled Model is labelled with the user's source
    model = Model::FromXmlString(printed, label, options_.mjcf_limits);
  } else {
    // Existing meshes must be read from disk: MuJoCo 2.2 loads them only
    // through a file-backed document (paths are absolute by now).
    static std::atomic<int> counter{0};
    std::filesystem::path tmp =
        std::filesystem::temp_directory_path() /
        absl::StrCat("calib-compose-", ::getpid(), "-", counter.fetch_add(1), ".xml");
    label = tmp.string();
    {
      std::ofstream out(tmp, std::ios::binary);
      out << printed;
      if (!out) return absl::InternalError(absl::StrCat(source_, ": cannot write ", label));
    }
    model = Model::FromFile(label);
    std::error_code ignored;
    std::filesystem::remove(tmp, ignored);
  }
  if (model.ok()) return model;
  std::string message(model.status().message());
  if (message.rfind(label + ": ", 0) == 0) message = message.substr(label.size() + 2);
  return absl::Status(model.status().code(), MapLoadError(message, printed));
}

// Every XML edit of a composition, up to the document MuJoCo gets.
}  // namespace compose_internal

namespace {

absl::Status Edit(absl::string_view mjcf, const RobotSpec& spec, const ComposeOptions& options,
                  Composer* composer, std::vector<std::string>* dropped) {
  if (!(options.extension_radius_m > 0) || !(options.extension_mass_kg > 0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("ComposeOptions: extension_radius_m (", options.extension_radius_m,
                     ") and extension_mass_kg (", options.extension_mass_kg, ") must be > 0"));
  }
  if (absl::Status s = composer->Parse(mjcf); !s.ok()) return s;
  if (absl::Status s = composer->InlineIncludes(); !s.ok()) return s;
  if (absl::Status s = composer->HandleAssets(dropped); !s.ok()) return s;
  return composer->AddSpecElements(spec);
}

absl::StatusOr<ComposedModel> Compose(absl::string_view mjcf, const RobotSpec& spec,
                                      const ComposeOptions& options, Composer& composer,
                                      const std::string& source) {
  std::vector<std::string> dropped;
  if (absl::Status s = Edit(mjcf, spec, options, &composer, &dropped); !s.ok()) return s;
  absl::StatusOr<Model> model = composer.Load();
  if (!model.ok()) return model.status();

  ComposedModel out{std::move(*model), spec, std::move(dropped), {}, {}, {}, {}, {}, {}, {}, {}};
  const Model& m = out.model;
  // Every element added above must be in the compiled model; a name the MJCF
  // writer could not keep (e.g. one holding a NUL) loses its element.
  auto lookup = [&](std::optional<int> id, const std::string& name) -> absl::StatusOr<int> {
    if (id.has_value()) return *id;
    return absl::InvalidArgumentError(absl::StrCat(
        "robot config: element \"", absl::CEscape(name),
        "\" added for it is missing from the compiled model; use plain printable names"));
  };
  auto site = [&](const std::string& name) { return lookup(m.SiteId(name), name); };
  for (const MarkerSpec& marker : spec.markers) {
    absl::StatusOr<int> id = site(MarkerSiteName(marker.id));
    if (!id.ok()) return id.status();
    out.marker_site_ids.push_back(*id);
    out.marker_body_ids.push_back(m.mj().site_bodyid[*id]);
  }
  for (const ExtensionSpec& x : spec.extensions) {
    absl::StatusOr<int> body = lookup(m.BodyId(ExtensionBodyName(x.name)), ExtensionBodyName(x.name));
    if (!body.ok()) return body.status();
    absl::StatusOr<int> tip = site(ExtensionTipSiteName(x.name));
    if (!tip.ok()) return tip.status();
    out.extension_body_ids.push_back(*body);
    out.extension_tip_site_ids.push_back(*tip);
  }
  for (const FingertipSpec& f : spec.fingertips) {
    absl::StatusOr<int> id = site(FingertipSiteName(f.name));
    if (!id.ok()) return id.status();
    out.fingertip_site_ids.push_back(*id);
    out.fingertip_body_ids.push_back(m.mj().site_bodyid[*id]);
  }
  for (const SensorSpec& sensor : spec.sensors) {
    std::optional<int> joint = m.JointId(sensor.joint);
    if (!joint.has_value()) {
      return absl::InvalidArgumentError(absl::StrCat("robot config: sensor joint \"", sensor.joint,
                                                     "\" is not a joint of the MJCF (", source,
                                                     ")"));
    }
    JointType type = m.GetJointType(*joint);
    if (type != JointType::kHinge && type != JointType::kSlide) {
      return absl::InvalidArgumentError(absl::StrCat("robot config: sensor joint \"", sensor.joint,
                                                     "\" must be a hinge or slide joint"));
    }
    out.sensor_joint_ids.push_back(*joint);
    out.sensor_qpos_addresses.push_back(m.JointQposAddress(*joint));
  }
  return out;
}

}  // namespace

std::string MarkerSiteName(absl::string_view marker_id) {
  return absl::StrCat("marker:", marker_id);
}
std::string ExtensionBodyName(absl::string_view name) { return absl::StrCat("ext:", name); }
std::string ExtensionTipSiteName(absl::string_view name) { return absl::StrCat("ext_tip:", name); }
std::string FingertipSiteName(absl::string_view name) { return absl::StrCat("fingertip:", name); }

absl::StatusOr<ComposedModel> ComposeModel(absl::string_view mjcf, const RobotSpec& spec,
                                           const ComposeOptions& options) {
  const std::string source = options.source_name.empty() ? "mjcf" : options.source_name;
  Composer composer(source, std::nullopt, options);
  return Compose(mjcf, spec, options, composer, source);
}

absl::StatusOr<ComposedModel> ComposeModelBundle(const ModelBundle& bundle, const RobotSpec& spec,
                                                 const ComposeOptions& options) {
  const std::string source = options.source_name.empty() ? bundle.main_name : options.source_name;
  Composer composer(
      source,
      [&bundle](const std::string& name) -> absl::StatusOr<std::string_view> {
        const ModelBundleFile* file = bundle.Find(name);
        if (file == nullptr) {
          return absl::NotFoundError("is not among the model's files (send it with the MJCF)");
        }
        return std::string_view(file->content);
      },
      options);
  return Compose(bundle.mjcf, spec, options, composer, source);
}

absl::StatusOr<ModelBundle> GatherModelBundle(const std::string& path,
                                              const ModelBundleLimits& limits) {
  absl::StatusOr<std::string> text = ReadFileToString(path);
  if (!text.ok()) return absl::NotFoundError(absl::StrCat(path, ": cannot read MJCF file"));
  const std::filesystem::path file(path);
  std::filesystem::path dir = file.parent_path();
  if (dir.empty()) dir = ".";
  ModelBundle bundle{.main_name = file.filename().string(), .mjcf = *std::move(text), .files = {}};
  // Each file is read once, however often it is named, and kept in the
  // order first named. A deque, so that views handed out stay valid.
  std::deque<ModelBundleFile> read_files;
  absl::flat_hash_map<std::string, const ModelBundleFile*> index;
  ModelFileLookup read = [&](const std::string& name) -> absl::StatusOr<std::string_view> {
    if (auto it = index.find(name); it != index.end()) return it->second->content;
    const std::filesystem::path on_disk = dir / name;
    std::error_code error;
    if (!std::filesystem::is_regular_file(on_disk, error)) {
      return absl::NotFoundError(absl::StrCat("not found (looked for ", on_disk.string(), ")"));
    }
    const auto size = static_cast<int64_t>(std::filesystem::file_size(on_disk, error));
    if (!error && size > limits.max_file_bytes) {
      return absl::InvalidArgumentError(absl::StrCat("is ", size, " bytes; the limit is ",
                                                     limits.max_file_bytes,
                                                     " bytes per file (max_file_bytes)"));
    }
    absl::StatusOr<std::string> content = ReadFileToString(on_disk.string());
    if (!content.ok()) return content.status();
    read_files.push_back({name, *std::move(content)});
    index.emplace(name, &read_files.back());
    return std::string_view(read_files.back().content);
  };
  Composer composer(bundle.main_name, read, {});
  std::vector<std::string> dropped;
  if (absl::Status s = Edit(bundle.mjcf, RobotSpec{}, {}, &composer, &dropped); !s.ok()) {
    return s;
  }
  bundle.files.assign(std::make_move_iterator(read_files.begin()),
                      std::make_move_iterator(read_files.end()));
  if (absl::Status s = CheckModelBundle(bundle, limits); !s.ok()) return s;
  return bundle;
}

absl::StatusOr<std::string> ComposeMjcfText(absl::string_view mjcf, const RobotSpec& spec,
                                            const ComposeOptions& options,
                                            std::vector<std::string>* dropped) {
  Composer composer(options.source_name.empty() ? "mjcf" : options.source_name, std::nullopt,
                    options);
  std::vector<std::string> ignored;
  // (ComposeMjcfText is for a self-contained document only.)
  if (absl::Status s = Edit(mjcf, spec, options, &composer, dropped != nullptr ? dropped : &ignored);
      !s.ok()) {
    return s;
  }
  return composer.Print();
}

absl::StatusOr<ComposedModel> ComposeModelFromFile(const std::string& path, const RobotSpec& spec,
                                                   const ComposeOptions& options) {
  absl::StatusOr<std::string> text = ReadFileToString(path);
  if (!text.ok()) return absl::NotFoundError(absl::StrCat(path, ": cannot read MJCF file"));
  std::filesystem::path dir = std::filesystem::path(path).parent_path();
  if (dir.empty()) dir = ".";
  const std::string source = options.source_name.empty() ? path : options.source_name;
  Composer composer(source, dir, options);
  return Compose(*text, spec, options, composer, source);
}

ComposedModel ComposedModel::WithModel(Model corrected) const {
  ComposedModel out{std::move(corrected), spec, dropped, marker_site_ids, marker_body_ids,
                    extension_body_ids, extension_tip_site_ids, fingertip_site_ids,
                    fingertip_body_ids, sensor_joint_ids, sensor_qpos_addresses};
  return out;
}

void ComposedModel::SetPose(const Eigen::VectorXd& angles_rad, mjData* data) const {
  CALIB_CHECK(angles_rad.size() == num_sensors());
  for (int i = 0; i < num_sensors(); ++i) data->qpos[sensor_qpos_addresses[i]] = angles_rad[i];
  mj_kinematics(&model.mj(), data);
}

void ComposedModel::MarkerPositions(const Eigen::VectorXd& angles_rad,
                                    const std::vector<Eigen::Vector3d>& site_positions_in_body,
                                    mjData* data, Eigen::Matrix3Xd* out) const {
  SetPose(angles_rad, data);
  MarkerPositionsFromKinematics(site_positions_in_body, *data, out);
}

void ComposedModel::MarkerPositionsFromKinematics(
    const std::vector<Eigen::Vector3d>& site_positions_in_body, const mjData& data,
    Eigen::Matrix3Xd* out) const {
  CALIB_CHECK(site_positions_in_body.size() == marker_body_ids.size());
  out->resize(3, static_cast<Eigen::Index>(marker_body_ids.size()));
  for (size_t i = 0; i < marker_body_ids.size(); ++i) {
    const int b = marker_body_ids[i];
    // xmat is row-major 3x3.
    Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> rotation(data.xmat + 9 * b);
    Eigen::Map<const Eigen::Vector3d> origin(data.xpos + 3 * b);
    out->col(static_cast<Eigen::Index>(i)) = origin + rotation * site_positions_in_body[i];
  }
}

std::vector<Eigen::Vector3d> ComposedModel::MeasuredMarkerPositions() const {
  std::vector<Eigen::Vector3d> positions;
  positions.reserve(spec.markers.size());
  for (const MarkerSpec& m : spec.markers) positions.push_back(m.position_m);
  return positions;
}

void ComposedModel::FingertipPositions(const mjData& data, Eigen::Matrix3Xd* out) const {
  out->resize(3, static_cast<Eigen::Index>(fingertip_site_ids.size()));
  for (size_t i = 0; i < fingertip_site_ids.size(); ++i) {
    out->col(static_cast<Eigen::Index>(i)) =
        Eigen::Map<const Eigen::Vector3d>(data.site_xpos + 3 * fingertip_site_ids[i]);
  }
}

}  // namespace calib
