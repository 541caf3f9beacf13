// Internal to calib/compose.cc and calib/compose_files.cc: the state of
// one composition (the MJCF document being edited) and the helpers both
// use. compose.cc adds the robot's markers, extensions and fingertips and
// loads the result; compose_files.cc resolves what the document refers to
// (includes, meshes, textures: from the disk or from a model bundle).
#ifndef CALIB_CALIB_COMPOSE_INTERNAL_H_
#define CALIB_CALIB_COMPOSE_INTERNAL_H_

#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "calib/compose.h"
#include "calib/model_bundle.h"
#include "tinyxml2.h"

namespace calib::compose_internal {

inline absl::string_view ToAbsl(std::string_view s) { return absl::string_view(s.data(), s.size()); }

using tinyxml2::XMLDocument;
using tinyxml2::XMLElement;

// Includes nest; MuJoCo itself refuses deep recursion, so do we.
constexpr int kMaxIncludeDepth = 16;

// Where an element of the composed document came from, for error messages.
struct Origin {
  std::string file;
  int line = 0;
};


// Calls fn on root and every element below it, depth first.
void ForEachElement(XMLElement* root, const std::function<void(XMLElement*)>& fn);
// The elements named `name` (every element for null) at or below root.
std::vector<XMLElement*> CollectElements(XMLElement* root, const char* name);


// The file names a bundle's document uses, resolved as MuJoCo 2.2 does
// (calib/model_bundle.h): the <compiler> directories in effect (the last
// <compiler> setting each wins; assetdir sets both) and strippath.
struct CompilerDirs {
  std::string meshdir;
  std::string texturedir;
  bool strippath = false;

  static CompilerDirs Of(XMLElement* root) {
    CompilerDirs dirs;
    for (XMLElement* compiler : CollectElements(root, "compiler")) {
      if (const char* d = compiler->Attribute("assetdir"); d != nullptr) {
        dirs.meshdir = dirs.texturedir = d;
      }
      if (const char* d = compiler->Attribute("meshdir"); d != nullptr) dirs.meshdir = d;
      if (const char* d = compiler->Attribute("texturedir"); d != nullptr) dirs.texturedir = d;
      if (const char* v = compiler->Attribute("strippath"); v != nullptr) {
        dirs.strippath = std::string_view(v) == "true";
      }
    }
    return dirs;
  }

  // The bundle name of `file` for an asset of `kind` (mesh, skin and hfield
  // use meshdir, textures texturedir).
  absl::StatusOr<std::string> Resolve(std::string_view kind, std::string_view file) const {
    if (strippath) {
      const size_t slash = file.find_last_of('/');
      if (slash != std::string_view::npos) file.remove_prefix(slash + 1);
    }
    return JoinModelFileName(kind == "texture" ? texturedir : meshdir, file);
  }
};


// The MuJoCo VFS name a bundle file gets: flat, lower case, keeping the
// extension MuJoCo dispatches on (.stl, .obj, .msh, .png, .skn, ...).
std::string VfsName(int index, std::string_view bundle_name);

// The state of one composition: the document being edited and what we know
// about where its elements came from.
class Composer {
 public:
  Composer(std::string source, std::optional<std::filesystem::path> base_dir,
           const ComposeOptions& options)
      : source_(std::move(source)), base_dir_(std::move(base_dir)), options_(options) {}
  // A composition whose includes and assets come from `files` (by bundle
  // name), never from the disk.
  Composer(std::string source, ModelFileLookup files, const ComposeOptions& options)
      : source_(std::move(source)), files_(std::move(files)), options_(options) {}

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
  // The references a bundle composition could not resolve, all at once.
  absl::Status ReportUnresolved() const;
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
  // Replaces `include` by the children of the document `text` (named
  // `file` in messages), then inlines their includes.
  absl::Status Splice(XMLElement* include, std::string_view text, const std::string& file,
                      int depth);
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

  absl::Status HandleBundleAssets();
  // The bundle file `name` or, when it is refused or missing, nullopt with
  // the problem noted for ReportUnresolved.
  std::optional<std::string_view> BundleFile(const XMLElement* e, std::string_view attribute,
                                             std::string_view value,
                                             const absl::StatusOr<std::string>& name);

  std::string source_;
  std::optional<std::filesystem::path> base_dir_;
  // Set for a bundle composition.
  ModelFileLookup files_;
  // A bundle composition's unresolved references, one line each.
  std::vector<std::string> unresolved_;
  // Bundle name -> VFS name, and the VFS files, of the assets kept.
  absl::flat_hash_map<std::string, std::string> vfs_names_;
  std::vector<MjcfAsset> assets_;
  ComposeOptions options_;
  XMLDocument doc_;
  absl::flat_hash_map<const XMLElement*, Origin> origins_;
  bool has_file_references_ = false;
  bool dropped_geoms_ = false;
};

}  // namespace calib::compose_internal

#endif  // CALIB_CALIB_COMPOSE_INTERNAL_H_
