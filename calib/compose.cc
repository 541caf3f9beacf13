#include "calib/compose.h"

#include <unistd.h>

#include <atomic>
#include <cctype>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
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
#include "calib/check.h"
#include "tinyxml2.h"

namespace calib {
namespace {

using tinyxml2::XMLDocument;
using tinyxml2::XMLElement;

// Includes nest; MuJoCo itself refuses deep recursion, so do we.
constexpr int kMaxIncludeDepth = 16;

// Where an element of the composed document came from, for error messages.
struct Origin {
  std::string file;
  int line = 0;
};

std::string Vec3(const Eigen::Vector3d& v) {
  return absl::StrFormat("%.17g %.17g %.17g", v.x(), v.y(), v.z());
}

void ForEachElement(XMLElement* root, const std::function<void(XMLElement*)>& fn) {
  if (root == nullptr) return;
  fn(root);
  for (XMLElement* child = root->FirstChildElement(); child != nullptr;) {
    XMLElement* next = child->NextSiblingElement();  // fn may not delete, but be safe
    ForEachElement(child, fn);
    child = next;
  }
}

std::vector<XMLElement*> CollectElements(XMLElement* root, const char* name) {
  std::vector<XMLElement*> found;
  ForEachElement(root, [&](XMLElement* e) {
    if (name == nullptr || std::string_view(e->Name()) == name) found.push_back(e);
  });
  return found;
}

// The state of one composition: the document being edited and what we know
// about where its elements came from.
class Composer {
 public:
  Composer(std::string source, std::optional<std::filesystem::path> base_dir,
           const ComposeOptions& options)
      : source_(std::move(source)), base_dir_(std::move(base_dir)), options_(options) {}

  absl::Status Parse(absl::string_view mjcf) {
    if (doc_.Parse(mjcf.data(), mjcf.size()) != tinyxml2::XML_SUCCESS) {
      return absl::InvalidArgumentError(
          absl::StrCat(source_, ":", doc_.ErrorLineNum(), ": malformed XML: ", doc_.ErrorStr()));
    }
    XMLElement* root = doc_.RootElement();
    if (root == nullptr || std::string_view(root->Name()) != "mujoco") {
      return absl::InvalidArgumentError(absl::StrCat(source_,
                                                     ": the root element must be <mujoco>, not <",
                                                     root != nullptr ? root->Name() : "", ">"));
    }
    // MuJoCo reads the root element only. Everything else at document level
    // goes: tinyxml2 accepts text after the root (up to a stray end tag) but
    // prints it as a document it cannot parse back (text not followed by
    // '<'), so a model CreateRobot accepted would not compose.
    for (tinyxml2::XMLNode* node = doc_.FirstChild(); node != nullptr;) {
      tinyxml2::XMLNode* next = node->NextSibling();
      if (node != root) doc_.DeleteChild(node);
      node = next;
    }
    return absl::OkStatus();
  }

  // Replaces every <include file> by the children of the included document's
  // root, recursively.
  absl::Status InlineIncludes() { return InlineIncludesIn(doc_.RootElement(), source_, 0); }

  absl::Status HandleAssets(std::vector<std::string>* dropped);
  absl::Status AddSpecElements(const RobotSpec& spec);
  // The edited document as MuJoCo gets it.
  std::string Print() const {
    tinyxml2::XMLPrinter printer;
    doc_.Print(&printer);
    return std::string(printer.CStr(), printer.CStrSize() > 0 ? printer.CStrSize() - 1 : 0);
  }
  absl::StatusOr<Model> Load();

 private:
  absl::Status InlineIncludesIn(XMLElement* root, const std::string& file, int depth);
  std::string Where(const XMLElement* e) const {
    auto it = origins_.find(e);
    if (it != origins_.end()) return absl::StrCat(it->second.file, ":", it->second.line);
    if (e->GetLineNum() > 0) return absl::StrCat(source_, ":", e->GetLineNum());
    return absl::StrCat(source_, " (an element calib added)");
  }
  // Copies `from` (of another document) into doc_, recording origins.
  XMLElement* CloneFrom(const XMLElement* from, const std::string& file);
  std::optional<std::filesystem::path> ResolveAsset(const char* file, const char* dir_attr) const;
  std::string MapLoadError(const std::string& message, const std::string& printed) const;

  std::string source_;
  std::optional<std::filesystem::path> base_dir_;
  ComposeOptions options_;
  XMLDocument doc_;
  absl::flat_hash_map<const XMLElement*, Origin> origins_;
  bool has_file_references_ = false;
  bool dropped_geoms_ = false;
};

XMLElement* Composer::CloneFrom(const XMLElement* from, const std::string& file) {
  XMLElement* copy = doc_.NewElement(from->Name());
  for (const tinyxml2::XMLAttribute* a = from->FirstAttribute(); a != nullptr; a = a->Next()) {
    copy->SetAttribute(a->Name(), a->Value());
  }
  origins_[copy] = Origin{file, from->GetLineNum()};
  for (const XMLElement* child = from->FirstChildElement(); child != nullptr;
       child = child->NextSiblingElement()) {
    copy->InsertEndChild(CloneFrom(child, file));
  }
  return copy;
}

absl::Status Composer::InlineIncludesIn(XMLElement* root, const std::string& file, int depth) {
  for (XMLElement* include : CollectElements(root, "include")) {
    const char* name = include->Attribute("file");
    if (!base_dir_.has_value()) {
      return absl::InvalidArgumentError(absl::StrCat(
          Where(include), ": <include> in an MJCF given as a document; it must be self-contained"));
    }
    if (name == nullptr) {
      return absl::InvalidArgumentError(absl::StrCat(Where(include), ": <include> without file"));
    }
    if (depth >= kMaxIncludeDepth) {
      return absl::InvalidArgumentError(
          absl::StrCat(Where(include), ": includes nested deeper than ", kMaxIncludeDepth));
    }
    std::filesystem::path path = *base_dir_ / name;
    absl::StatusOr<std::string> text = ReadFileToString(path.string());
    if (!text.ok()) {
      return absl::NotFoundError(
          absl::StrCat(Where(include), ": cannot read included file ", path.string()));
    }
    XMLDocument included;
    if (included.Parse(text->data(), text->size()) != tinyxml2::XML_SUCCESS) {
      return absl::InvalidArgumentError(absl::StrCat(path.string(), ":", included.ErrorLineNum(),
                                                     ": malformed XML: ", included.ErrorStr()));
    }
    const XMLElement* inc_root = included.RootElement();
    if (inc_root == nullptr || std::string_view(inc_root->Name()) != "mujoco") {
      return absl::InvalidArgumentError(
          absl::StrCat(path.string(), ": an included file's root element must be <mujoco>"));
    }
    XMLElement* parent = include->Parent()->ToElement();
    tinyxml2::XMLNode* after = include;
    std::vector<XMLElement*> inserted;
    for (const XMLElement* child = inc_root->FirstChildElement(); child != nullptr;
         child = child->NextSiblingElement()) {
      XMLElement* copy = CloneFrom(child, path.string());
      parent->InsertAfterChild(after, copy);
      after = copy;
      inserted.push_back(copy);
    }
    parent->DeleteChild(include);
    for (XMLElement* e : inserted) {
      if (absl::Status s = InlineIncludesIn(e, path.string(), depth + 1); !s.ok()) return s;
    }
  }
  return absl::OkStatus();
}

// The file an asset refers to if it exists (from a file-backed document),
// else nullopt. `dir_attr` is the <compiler> attribute for its kind.
std::optional<std::filesystem::path> Composer::ResolveAsset(const char* file,
                                                            const char* dir_attr) const {
  if (!base_dir_.has_value()) return std::nullopt;
  std::filesystem::path path(file);
  if (path.is_relative()) {
    std::filesystem::path dir = *base_dir_;
    for (XMLElement* compiler :
         CollectElements(const_cast<XMLElement*>(doc_.RootElement()), "compiler")) {
      if (const char* d = compiler->Attribute("assetdir"); d != nullptr) dir = *base_dir_ / d;
      if (const char* d = compiler->Attribute(dir_attr); d != nullptr) dir = *base_dir_ / d;
    }
    path = dir / path;
  }
  std::error_code error;
  if (!std::filesystem::is_regular_file(path, error)) return std::nullopt;
  return std::filesystem::absolute(path, error);
}

// An asset's name: its name attribute or, as MuJoCo does, its file's stem.
std::string AssetName(const XMLElement* e) {
  if (const char* name = e->Attribute("name"); name != nullptr) return name;
  const char* file = e->Attribute("file");
  return file != nullptr ? std::filesystem::path(file).stem().string() : "";
}

// The <compiler> directory attribute MuJoCo resolves an asset kind against.
const char* AssetDirAttribute(absl::string_view kind) {
  return kind == "mesh" || kind == "skin" ? "meshdir" : "texturedir";
}

absl::Status Composer::HandleAssets(std::vector<std::string>* dropped) {
  XMLElement* root = doc_.RootElement();
  // Dropped asset names by kind ("mesh", "texture", "hfield", "skin").
  absl::flat_hash_map<std::string, absl::flat_hash_set<std::string>> dropped_assets;
  for (XMLElement* asset_block : CollectElements(root, "asset")) {
    for (XMLElement* e = asset_block->FirstChildElement(); e != nullptr;) {
      XMLElement* next = e->NextSiblingElement();
      const std::string kind = e->Name();
      // Every attribute naming a file: file, and a cube texture's fileright,
      // fileleft, ...
      std::vector<const tinyxml2::XMLAttribute*> files;
      for (const tinyxml2::XMLAttribute* a = e->FirstAttribute(); a != nullptr; a = a->Next()) {
        if (absl::StartsWith(a->Name(), "file")) files.push_back(a);
      }
      std::string missing;
      std::vector<std::pair<std::string, std::string>> resolved;
      for (const tinyxml2::XMLAttribute* a : files) {
        std::optional<std::filesystem::path> path =
            ResolveAsset(a->Value(), AssetDirAttribute(kind));
        if (!path.has_value()) {
          missing = a->Value();
          break;
        }
        resolved.emplace_back(a->Name(), path->string());
      }
      if (files.empty()) {
        // Built in or given inline: nothing to resolve.
      } else if (missing.empty()) {
        for (const auto& [attribute, path] : resolved)
          e->SetAttribute(attribute.c_str(), path.c_str());
        has_file_references_ = true;
      } else if (!options_.drop_missing_assets) {
        return absl::NotFoundError(
            absl::StrCat(Where(e), ": ", kind, " file ", missing, " not supplied"));
      } else {
        const std::string name = AssetName(e);
        dropped->push_back(absl::StrCat(kind, " \"", name, "\" (", Where(e), "): file ", missing,
                                        " not supplied"));
        dropped_assets[kind].insert(name);
        asset_block->DeleteChild(e);
      }
      e = next;
    }
  }
  // Paths are absolute now, so directory settings must not apply twice.
  for (XMLElement* compiler : CollectElements(root, "compiler")) {
    compiler->DeleteAttribute("meshdir");
    compiler->DeleteAttribute("texturedir");
    compiler->DeleteAttribute("assetdir");
  }
  if (dropped_assets.empty()) return absl::OkStatus();
  const absl::flat_hash_set<std::string> dropped_meshes = dropped_assets["mesh"];
  const absl::flat_hash_set<std::string> dropped_hfields = dropped_assets["hfield"];
  const absl::flat_hash_set<std::string> dropped_textures = dropped_assets["texture"];

  absl::flat_hash_set<std::string> dropped_geoms;
  std::vector<XMLElement*> to_delete;
  ForEachElement(root, [&](XMLElement* e) {
    const std::string_view kind = e->Name();
    const char* mesh = e->Attribute("mesh");
    if (kind == "geom" && mesh != nullptr && dropped_meshes.contains(mesh)) {
      const bool in_default = std::string_view(e->Parent()->Value()) == "default";
      if (in_default) {
        dropped->push_back(absl::StrCat("default geom mesh attribute (", Where(e),
                                        "): dropped mesh \"", mesh, "\""));
        e->DeleteAttribute("mesh");
      } else {
        const char* name = e->Attribute("name");
        dropped->push_back(absl::StrCat("geom",
                                        name != nullptr ? absl::StrCat(" \"", name, "\"") : "",
                                        " (", Where(e), "): uses dropped mesh \"", mesh, "\""));
        if (name != nullptr) dropped_geoms.insert(name);
        to_delete.push_back(e);
      }
    }
    const char* hfield = e->Attribute("hfield");
    if (kind == "geom" && hfield != nullptr && dropped_hfields.contains(hfield)) {
      const char* name = e->Attribute("name");
      dropped->push_back(absl::StrCat("geom",
                                      name != nullptr ? absl::StrCat(" \"", name, "\"") : "", " (",
                                      Where(e), "): uses dropped hfield \"", hfield, "\""));
      if (name != nullptr) dropped_geoms.insert(name);
      to_delete.push_back(e);
    }
    const char* texture = e->Attribute("texture");
    if (kind == "material" && texture != nullptr && dropped_textures.contains(texture)) {
      dropped->push_back(absl::StrCat("material texture reference (", Where(e),
                                      "): dropped texture \"", texture, "\""));
      e->DeleteAttribute("texture");
    }
  });
  // Contact pairs naming a dropped geom would no longer compile.
  for (XMLElement* pair : CollectElements(root, "pair")) {
    const char* g1 = pair->Attribute("geom1");
    const char* g2 = pair->Attribute("geom2");
    if ((g1 != nullptr && dropped_geoms.contains(g1)) ||
        (g2 != nullptr && dropped_geoms.contains(g2))) {
      dropped->push_back(absl::StrCat("contact pair (", Where(pair), "): uses a dropped geom"));
      to_delete.push_back(pair);
    }
  }
  for (XMLElement* e : to_delete) e->Parent()->DeleteChild(e);
  dropped_geoms_ = !to_delete.empty();
  // A moving body that lost its only geoms has no mass and would not compile;
  // a mass floor makes it compile without changing the kinematics.
  if (dropped_geoms_) {
    XMLElement* compiler = root->FirstChildElement("compiler");
    if (compiler == nullptr) {
      compiler = doc_.NewElement("compiler");
      root->InsertFirstChild(compiler);
    }
    if (compiler->Attribute("boundmass") == nullptr) {
      compiler->SetAttribute("boundmass", "1e-6");
      compiler->SetAttribute("boundinertia", "1e-12");
      dropped->push_back(
          "(compiler boundmass=1e-6 boundinertia=1e-12 added so bodies that lost their geoms "
          "still compile)");
    }
  }
  return absl::OkStatus();
}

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
  if (!has_file_references_) {
    label = source_;  // the compiled Model is labelled with the user's source
    model = Model::FromXmlString(printed, label);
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
                                      const ComposeOptions& options, std::string source,
                                      std::optional<std::filesystem::path> base_dir) {
  Composer composer(source, std::move(base_dir), options);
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
  return Compose(mjcf, spec, options, options.source_name.empty() ? "mjcf" : options.source_name,
                 std::nullopt);
}

absl::StatusOr<std::string> ComposeMjcfText(absl::string_view mjcf, const RobotSpec& spec,
                                            const ComposeOptions& options,
                                            std::vector<std::string>* dropped) {
  Composer composer(options.source_name.empty() ? "mjcf" : options.source_name, std::nullopt,
                    options);
  std::vector<std::string> ignored;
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
  return Compose(*text, spec, options, options.source_name.empty() ? path : options.source_name,
                 dir);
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
