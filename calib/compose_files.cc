// What a composed document refers to: <include> files inlined, and the
// assets (meshes, textures, height fields, skins) resolved, from the disk
// next to the MJCF or from a model bundle (compose_internal.h).
#include <cctype>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <optional>
#include <string_view>
#include <utility>

#include "absl/container/flat_hash_set.h"
#include "absl/strings/escaping.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "calib/compose_internal.h"

namespace calib::compose_internal {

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
std::string VfsName(int index, std::string_view bundle_name) {
  std::string extension;
  const size_t dot = bundle_name.find_last_of("./");
  if (dot != std::string_view::npos && bundle_name[dot] == '.') {
    for (char c : bundle_name.substr(dot + 1)) {
      if (std::isalnum(static_cast<unsigned char>(c))) {
        extension.push_back(static_cast<char>(std::tolower(static_cast<unsigned char>(c))));
      }
    }
  }
  return absl::StrCat("calib_asset_", index, extension.empty() ? "" : ".", extension);
}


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
    if (files_ && name != nullptr && depth < kMaxIncludeDepth) {
      std::optional<std::string_view> text =
          BundleFile(include, "file", name, NormalizeModelFileName(name));
      const std::string label = NormalizeModelFileName(name).value_or(name);
      XMLElement* parent = include->Parent()->ToElement();
      if (!text.has_value()) {
        parent->DeleteChild(include);
        continue;
      }
      if (absl::Status s = Splice(include, *text, label, depth); !s.ok()) return s;
      continue;
    }
    if (!base_dir_.has_value() && !files_) {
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
    if (absl::Status s = Splice(include, *text, path.string(), depth); !s.ok()) return s;
  }
  return absl::OkStatus();
}

absl::Status Composer::Splice(XMLElement* include, std::string_view text, const std::string& file,
                              int depth) {
  XMLDocument included;
  if (included.Parse(text.data(), text.size()) != tinyxml2::XML_SUCCESS) {
    return absl::InvalidArgumentError(
        absl::StrCat(file, ":", included.ErrorLineNum(), ": malformed XML: ", included.ErrorStr()));
  }
  const XMLElement* inc_root = included.RootElement();
  if (inc_root == nullptr || std::string_view(inc_root->Name()) != "mujoco") {
    return absl::InvalidArgumentError(
        absl::StrCat(file, ": an included file's root element must be <mujoco>"));
  }
  XMLElement* parent = include->Parent()->ToElement();
  tinyxml2::XMLNode* after = include;
  std::vector<XMLElement*> inserted;
  for (const XMLElement* child = inc_root->FirstChildElement(); child != nullptr;
       child = child->NextSiblingElement()) {
    XMLElement* copy = CloneFrom(child, file);
    parent->InsertAfterChild(after, copy);
    after = copy;
    inserted.push_back(copy);
  }
  parent->DeleteChild(include);
  for (XMLElement* e : inserted) {
    if (absl::Status s = InlineIncludesIn(e, file, depth + 1); !s.ok()) return s;
  }
  return absl::OkStatus();
}

std::optional<std::string_view> Composer::BundleFile(const XMLElement* e,
                                                     std::string_view attribute,
                                                     std::string_view value,
                                                     const absl::StatusOr<std::string>& name) {
  const std::string where = absl::StrCat(Where(e), ": <", e->Name(), " ", ToAbsl(attribute),
                                         "=\"", absl::CEscape(ToAbsl(value)), "\">");
  if (!name.ok()) {
    unresolved_.push_back(absl::StrCat(where, " refers to ", name.status().message()));
    return std::nullopt;
  }
  absl::StatusOr<std::string_view> content = files_(*name);
  if (!content.ok()) {
    unresolved_.push_back(absl::StrCat(where, ": \"", *name, "\" ", content.status().message()));
    return std::nullopt;
  }
  return *content;
}

absl::Status Composer::ReportUnresolved() const {
  if (unresolved_.empty()) return absl::OkStatus();
  return absl::InvalidArgumentError(absl::StrCat(
      source_, ": ", unresolved_.size(),
      unresolved_.size() == 1 ? " file reference does not resolve: "
                              : " file references do not resolve: ",
      absl::StrJoin(unresolved_, "; ")));
}

absl::Status Composer::HandleBundleAssets() {
  XMLElement* root = doc_.RootElement();
  const CompilerDirs dirs = CompilerDirs::Of(root);
  for (XMLElement* asset_block : CollectElements(root, "asset")) {
    for (XMLElement* e = asset_block->FirstChildElement(); e != nullptr;
         e = e->NextSiblingElement()) {
      const std::string kind = e->Name();
      std::vector<std::pair<std::string, std::string>> renamed;
      for (const tinyxml2::XMLAttribute* a = e->FirstAttribute(); a != nullptr; a = a->Next()) {
        if (!absl::StartsWith(a->Name(), "file")) continue;
        absl::StatusOr<std::string> name = dirs.Resolve(kind, a->Value());
        std::optional<std::string_view> content = BundleFile(e, a->Name(), a->Value(), name);
        if (!content.has_value()) continue;
        auto [it, added] = vfs_names_.try_emplace(*name, VfsName(vfs_names_.size(), *name));
        if (added) assets_.push_back(MjcfAsset{it->second, *content});
        renamed.emplace_back(a->Name(), it->second);
      }
      for (const auto& [attribute, vfs_name] : renamed) {
        e->SetAttribute(attribute.c_str(), vfs_name.c_str());
      }
    }
  }
  // The names are flat VFS names now: no directory may apply to them.
  for (XMLElement* compiler : CollectElements(root, "compiler")) {
    for (const char* attribute : {"meshdir", "texturedir", "assetdir", "strippath"}) {
      compiler->DeleteAttribute(attribute);
    }
  }
  return ReportUnresolved();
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

// The <compiler> directory attribute MuJoCo resolves an asset kind against
// (mesh, skin and hfield files: meshdir; textures: texturedir).
const char* AssetDirAttribute(absl::string_view kind) {
  return kind == "texture" ? "texturedir" : "meshdir";
}

absl::Status Composer::HandleAssets(std::vector<std::string>* dropped) {
  // A bundle is complete or refused: nothing of it is dropped.
  if (files_) return HandleBundleAssets();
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


}  // namespace calib::compose_internal
