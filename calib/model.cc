#include "calib/model.h"

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <utility>
#include <vector>

#include "absl/container/flat_hash_set.h"
#include "absl/algorithm/container.h"
#include "absl/strings/ascii.h"
#include "absl/strings/escaping.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "calib/check.h"
#include "tinyxml2.h"

namespace calib {
namespace {

// Debian's Abseil is built without std::string_view aliasing, so
// absl::string_view is its own type; this library's API takes std::string_view.
absl::string_view ToAbsl(std::string_view s) { return absl::string_view(s.data(), s.size()); }

// The file name the in-memory document gets inside the VFS; MuJoCo never
// shows it in messages we return (we prefix source_name instead).
constexpr char kVfsFileName[] = "calib_model.xml";

// MuJoCo's error buffer; its messages are a few lines long.
constexpr int kErrorBufferSize = 4096;

// Thrown by the installed mju_user_error handler and caught at every entry
// point of this file; never escapes the library.
class MujocoError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

[[noreturn]] void ThrowMujocoError(const char* msg) {
  throw MujocoError(msg != nullptr ? msg : "(no message)");
}

void LogMujocoWarning(const char* msg) {
  std::fprintf(stderr, "calib: MuJoCo warning: %s\n", msg != nullptr ? msg : "(no message)");
}

// MuJoCo messages span several lines ("...\n\nElement 'joint', line 12");
// a Status message reads better on one.
std::string OneLine(std::string_view text) {
  std::vector<absl::string_view> words =
      absl::StrSplit(ToAbsl(text), absl::ByAnyChar(" \t\r\n"), absl::SkipEmpty());
  return absl::StrJoin(words, " ");
}

// Adds `contents` to `vfs` as file `name`; false if the VFS refused it.
// With `terminate`, one spare byte keeps the buffer NUL-terminated whatever
// the XML parser does; binary assets get their exact size (MuJoCo checks an
// STL's size against its triangle count).
bool AddVfsFile(mjVFS* vfs, const char* name, std::string_view contents, bool terminate) {
  const int size = static_cast<int>(contents.size()) + (terminate ? 1 : 0);
  if (size <= 0 || mj_makeEmptyFileVFS(vfs, name, size) != 0) return false;
  const int index = mj_findFileVFS(vfs, name);
  if (index < 0) return false;
  char* buffer = static_cast<char*>(vfs->filedata[index]);
  std::memcpy(buffer, contents.data(), contents.size());
  if (terminate) buffer[contents.size()] = '\0';
  return true;
}

// Loads through mj_loadXML and turns both its error buffer and any
// mju_error into a Status. With `contents`, `filename` is that document in a
// VFS; without, it is read from disk.
absl::StatusOr<std::pair<MjModelPtr, std::string>> LoadXml(
    const char* filename, std::optional<std::string_view> contents, std::string_view source_name,
    std::span<const MjcfAsset> assets = {}) {
  // MuJoCo 2.2 keeps the last parsed model in a process-wide slot (for
  // mj_saveLastXML); serialise our loads rather than rely on its locking.
  static std::mutex load_mutex;
  std::lock_guard<std::mutex> lock(load_mutex);
  // One VFS for all loads, under the lock: an mjVFS is 2 MB of fixed arrays
  // that mj_defaultVFS and mj_deleteVFS each zero, which cost more than
  // compiling a small model (3 memsets and fresh pages per load). Each load
  // adds its one file and removes it again, so the VFS is empty between loads.
  static mjVFS* const vfs = [] {
    auto* v = new mjVFS;
    mj_defaultVFS(v);
    return v;
  }();
  // Whatever happens below, the VFS is left empty for the next load.
  struct EmptyVfs {
    ~EmptyVfs() {
      while (vfs->nfile > 0) mj_deleteFileVFS(vfs, vfs->filename[vfs->nfile - 1]);
    }
  } empty_vfs;
  if (contents.has_value() && !AddVfsFile(vfs, filename, *contents, /*terminate=*/true)) {
    return absl::InternalError(
        absl::StrCat(ToAbsl(source_name), ": cannot add MJCF to a MuJoCo VFS"));
  }
  for (const MjcfAsset& asset : assets) {
    bool added = false;
    try {
      added = AddVfsFile(vfs, asset.name.c_str(), asset.content, /*terminate=*/false);
    } catch (const MujocoError& e) {
      added = false;
    }
    if (!added) {
      return absl::InvalidArgumentError(absl::StrCat(
          ToAbsl(source_name), ": cannot add file \"", asset.name, "\" to a MuJoCo VFS"));
    }
  }

  char error[kErrorBufferSize] = "";
  MjModelPtr model;
  try {
    model.reset(mj_loadXML(filename, contents.has_value() ? vfs : nullptr, error, sizeof(error)));
  } catch (const MujocoError& e) {
    return absl::InvalidArgumentError(absl::StrCat(
        ToAbsl(source_name), ": MuJoCo error while loading MJCF: ", OneLine(e.what())));
  }
  if (model == nullptr) {
    return absl::InvalidArgumentError(absl::StrCat(
        ToAbsl(source_name),
        ": MJCF rejected by MuJoCo: ", error[0] != '\0' ? OneLine(error) : "(no message)"));
  }
  // A model that compiled with a non-empty buffer carries compiler warnings.
  std::string warning = OneLine(error);
  if (!warning.empty()) {
    std::fprintf(stderr, "calib: %s: MuJoCo warning while loading: %s\n",
                 std::string(source_name).c_str(), warning.c_str());
  }
  return std::make_pair(std::move(model), std::move(warning));
}

// The number of bodies (or joints) a <composite> generates: the product of
// its `count` attribute (up to 3 integers), at least 1.
int64_t CompositeCount(const tinyxml2::XMLElement& composite) {
  const char* count = composite.Attribute("count");
  if (count == nullptr) return 1;
  int64_t product = 1;
  for (absl::string_view part : absl::StrSplit(count, ' ', absl::SkipWhitespace())) {
    int64_t n = 0;
    if (absl::SimpleAtoi(part, &n) && n > 1) product = std::min<int64_t>(product * n, 1LL << 40);
  }
  return product;
}

// The memory MuJoCo allocates for arrays whose length a document declares in
// an attribute, summed over the document (an estimate: an upper bound for
// the common cases). A few bytes of MJCF can otherwise ask for gigabytes:
// <size nuserdata="100000000"> took 5 s and 800 MB per mjData, a builtin
// 8000x8000 <texture> 19 s and 2.2 GB, and MuJoCo's compiler makes an mjData
// itself, under the process-wide load lock.
class DeclaredArrays {
 public:
  // Adds the arrays `element` declares; false if one of its attributes is not
  // an integer (MuJoCo would size an array by it, so it is refused).
  bool Add(const tinyxml2::XMLElement& element) {
    const absl::string_view name = element.Name();
    if (name == "size") {
      for (const tinyxml2::XMLAttribute* a = element.FirstAttribute(); a != nullptr;
           a = a->Next()) {
        const absl::string_view attribute = a->Name();
        double n = 0;
        if (!Read(element, a->Name(), &n)) return false;
        // njmax sizes the dense constraint matrices (efc_AR is njmax^2);
        // nkey and nuser_* multiply a per-element array, bounded later.
        double bytes = 8 * n;
        if (attribute == "njmax") bytes = 8 * n * n;
        if (attribute == "nconmax") bytes = n * sizeof(mjContact);
        // A key holds qpos, qvel, act, ctrl and mocap poses: under 16 values
        // per element.
        if (attribute == "nkey") bytes *= 16;
        if (attribute == "nkey" || absl::StartsWith(attribute, "nuser_")) {
          per_element_bytes_.push_back({bytes, &element, a->Name()});
          continue;
        }
        Note(bytes, element, a->Name());
      }
    } else if (name == "texture" && element.Attribute("builtin") != nullptr) {
      // RGB; a cube or skybox (the default type) has 6 width x width faces.
      double width = 0, height = 0;
      if (!Read(element, "width", &width) || !Read(element, "height", &height)) return false;
      const char* type = element.Attribute("type");
      const bool flat = type != nullptr && absl::string_view(type) == "2d";
      Note(3 * width * (flat ? height : std::max(height, 6 * width)), element, "width");
    } else if (name == "hfield") {
      double rows = 0, cols = 0;
      if (!Read(element, "nrow", &rows) || !Read(element, "ncol", &cols)) return false;
      Note(sizeof(float) * rows * cols, element, "nrow");
    }
    return true;
  }

  // The total, with each nkey / nuser_* multiplied by `elements` (at least
  // the number of joints, bodies, ... whose array it sizes).
  double TotalBytes(int64_t elements) {
    for (const PerElement& p : per_element_bytes_) {
      Note(p.bytes * static_cast<double>(elements), *p.element, p.attribute);
    }
    per_element_bytes_.clear();
    return total_bytes_;
  }

  // The attribute that declared the most, e.g. "<size nuserdata> at line 3".
  std::string Largest() const {
    if (largest_ == nullptr) return "";
    return absl::StrCat("<", largest_->Name(), " ", largest_attribute_, "> at line ",
                        largest_->GetLineNum());
  }

 private:
  struct PerElement {
    double bytes;
    const tinyxml2::XMLElement* element;
    const char* attribute;
  };

  // An absent attribute reads as 0; a negative one (MuJoCo's "automatic") too.
  static bool Read(const tinyxml2::XMLElement& element, const char* attribute, double* out) {
    *out = 0;
    const char* text = element.Attribute(attribute);
    if (text == nullptr) return true;
    int64_t value = 0;
    if (!absl::SimpleAtoi(text, &value)) return false;
    *out = static_cast<double>(std::max<int64_t>(value, 0));
    return true;
  }

  void Note(double bytes, const tinyxml2::XMLElement& element, const char* attribute) {
    total_bytes_ += bytes;
    if (bytes > largest_bytes_) {
      largest_bytes_ = bytes;
      largest_ = &element;
      largest_attribute_ = attribute;
    }
  }

  double total_bytes_ = 0;
  double largest_bytes_ = 0;
  const tinyxml2::XMLElement* largest_ = nullptr;
  const char* largest_attribute_ = "";
  std::vector<PerElement> per_element_bytes_;
};

// An MJCF given as a string must be self-contained: MuJoCo would otherwise
// read any path named in a file attribute (include, mesh, texture, hfield,
// skin) from this machine's disk. It must also be within `limits`. Syntax
// errors are left for MuJoCo to report.
absl::Status CheckDocument(std::string_view xml, std::string_view source_name,
                           const MjcfLimits& limits,
                           const absl::flat_hash_set<std::string>& asset_names = {}) {
  // The parser stops at a NUL; refuse instead of silently compiling a prefix.
  if (xml.find('\0') != std::string_view::npos) {
    return absl::InvalidArgumentError(
        absl::StrCat(ToAbsl(source_name), ": MJCF contains a NUL byte at offset ", xml.find('\0')));
  }
  if (xml.size() >= static_cast<size_t>(INT32_MAX)) {
    return absl::InvalidArgumentError(absl::StrCat(ToAbsl(source_name), ": MJCF is too large"));
  }
  if (static_cast<int64_t>(xml.size()) > limits.max_bytes) {
    return absl::InvalidArgumentError(absl::StrCat(ToAbsl(source_name), ": MJCF is ", xml.size(),
                                                   " bytes; the limit is ", limits.max_bytes,
                                                   " (max_bytes)"));
  }
  tinyxml2::XMLDocument doc;
  if (doc.Parse(xml.data(), xml.size()) != tinyxml2::XML_SUCCESS) return absl::OkStatus();
  // MuJoCo would also load a <robot> root as URDF, which the composer (and
  // so every job) refuses: refuse it here, where CreateRobot checks.
  if (const tinyxml2::XMLElement* root = doc.RootElement();
      root != nullptr && std::string_view(root->Name()) != "mujoco") {
    return absl::InvalidArgumentError(
        absl::StrCat(ToAbsl(source_name), ": the root element must be <mujoco>, not <",
                     absl::CEscape(root->Name()), "> (calib takes MJCF, not URDF)"));
  }
  int64_t elements = 0, bodies = 0, joints = 0;
  DeclaredArrays arrays;
  // Counting stops at the first limit passed: the rest is never walked.
  auto over = [&](const char* what, int64_t limit, const char* field) {
    return absl::InvalidArgumentError(absl::StrCat(ToAbsl(source_name), ": MJCF has more than ",
                                                   limit, " ", what, "; the limit is ", limit,
                                                   " (", field, ")"));
  };
  std::vector<const tinyxml2::XMLElement*> pending = {doc.RootElement()};
  while (!pending.empty()) {
    const tinyxml2::XMLElement* element = pending.back();
    pending.pop_back();
    if (element == nullptr) continue;
    for (const tinyxml2::XMLAttribute* a = element->FirstAttribute(); a != nullptr; a = a->Next()) {
      // A supplied asset is read from MuJoCo's VFS; anything else would be
      // read from this machine's disk.
      const bool supplied = std::string_view(element->Name()) != "include" &&
                            asset_names.contains(absl::string_view(a->Value()));
      if (absl::StartsWith(a->Name(), "file") && !supplied) {
        return absl::InvalidArgumentError(absl::StrCat(
            ToAbsl(source_name), ": <", element->Name(), "> at line ", element->GetLineNum(),
            " refers to a file (", a->Name(), "=\"", absl::CEscape(a->Value()),
            "\"); an MJCF given as a document must be self-contained (use primitive geoms, "
            "not meshes or includes)"));
      }
    }
    const absl::string_view name = element->Name();
    if (name == "body") ++bodies;
    if (name == "joint" || name == "freejoint") ++joints;
    if (name == "composite") {
      const int64_t generated = CompositeCount(*element);
      bodies += generated;
      joints += generated;
    }
    if (++elements > limits.max_elements) {
      return over("elements", limits.max_elements, "max_elements");
    }
    if (bodies > limits.max_bodies) {
      return over("<body> elements", limits.max_bodies, "max_bodies");
    }
    if (joints > limits.max_joints) {
      return over("<joint> elements", limits.max_joints, "max_joints");
    }
    if (!arrays.Add(*element)) {
      return absl::InvalidArgumentError(absl::StrCat(
          ToAbsl(source_name), ": <", element->Name(), "> at line ", element->GetLineNum(),
          " sizes an array by an attribute that is not an integer"));
    }
    for (const tinyxml2::XMLElement* child = element->FirstChildElement(); child != nullptr;
         child = child->NextSiblingElement()) {
      pending.push_back(child);
    }
  }
  if (const double bytes = arrays.TotalBytes(elements);
      bytes > static_cast<double>(limits.max_array_bytes)) {
    return absl::InvalidArgumentError(absl::StrCat(
        ToAbsl(source_name), ": MJCF declares arrays of ",
        static_cast<int64_t>(std::min(bytes, 9e18)), " bytes (the largest: ", arrays.Largest(),
        "); the limit is ", limits.max_array_bytes, " bytes (max_array_bytes)"));
  }
  return absl::OkStatus();
}

// Indexes the names of `count` objects of `type`; unnamed ones are skipped.
absl::flat_hash_map<std::string, int> IndexNames(const mjModel& model, mjtObj type, int count) {
  absl::flat_hash_map<std::string, int> index;
  index.reserve(count);
  for (int id = 0; id < count; ++id) {
    const char* name = mj_id2name(&model, type, id);
    if (name != nullptr && name[0] != '\0') index.emplace(name, id);
  }
  return index;
}

std::optional<int> Lookup(const absl::flat_hash_map<std::string, int>& index,
                          std::string_view name) {
  auto it = index.find(ToAbsl(name));
  if (it == index.end()) return std::nullopt;
  return it->second;
}

std::string_view NameOf(const mjModel& model, mjtObj type, int id) {
  const char* name = mj_id2name(&model, type, id);
  return name != nullptr ? std::string_view(name) : std::string_view();
}

bool IsPlainName(std::string_view name) {
  if (name.empty() || name.front() == '-') return false;
  for (char c : name) {
    if (!absl::ascii_isalnum(static_cast<unsigned char>(c)) && c != '_' && c != '-') return false;
  }
  return true;
}

// A regular file we can open for reading (directories do not count).
bool FileExists(const std::string& path) {
  std::error_code error;
  return std::filesystem::is_regular_file(path, error) && std::ifstream(path).good();
}

}  // namespace

void InstallMujocoHandlers() {
  // A function-local static initialises exactly once, even under concurrent
  // first calls; the assignments happen before any caller proceeds.
  static const bool installed = [] {
    mju_user_error = ThrowMujocoError;
    mju_user_warning = LogMujocoWarning;
    return true;
  }();
  (void)installed;
}

absl::Status GuardMujoco(std::string_view what, absl::FunctionRef<void()> fn) {
  InstallMujocoHandlers();
  try {
    fn();
  } catch (const MujocoError& e) {
    return absl::InternalError(absl::StrCat(ToAbsl(what), ": MuJoCo error: ", OneLine(e.what())));
  }
  return absl::OkStatus();
}

Model::Model(MjModelPtr model, std::string source_name, std::string load_warning)
    : model_(std::move(model)),
      source_name_(std::move(source_name)),
      load_warning_(std::move(load_warning)),
      joint_ids_(IndexNames(*model_, mjOBJ_JOINT, model_->njnt)),
      body_ids_(IndexNames(*model_, mjOBJ_BODY, model_->nbody)),
      site_ids_(IndexNames(*model_, mjOBJ_SITE, model_->nsite)) {}

absl::Status CheckMjcfDocument(std::string_view xml, std::string_view source_name,
                               const MjcfLimits& limits) {
  return CheckDocument(xml, source_name, limits);
}

absl::Status MjcfLimits::Validate() const {
  for (auto [field, value] : {std::pair<const char*, int64_t>{"max_bytes", max_bytes},
                              {"max_bodies", max_bodies},
                              {"max_joints", max_joints},
                              {"max_elements", max_elements},
                              {"max_array_bytes", max_array_bytes}}) {
    if (value < 1) {
      return absl::InvalidArgumentError(absl::StrCat(field, " is ", value, "; must be >= 1"));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<Model> Model::FromXmlString(std::string_view xml, std::string_view source_name,
                                           const MjcfLimits& limits) {
  InstallMujocoHandlers();
  if (absl::Status s = CheckDocument(xml, source_name, limits); !s.ok()) return s;
  auto loaded = LoadXml(kVfsFileName, xml, source_name);
  if (!loaded.ok()) return loaded.status();
  return Model(std::move(loaded->first), std::string(source_name), std::move(loaded->second));
}

absl::StatusOr<Model> Model::FromXmlStringWithAssets(std::string_view xml,
                                                     std::string_view source_name,
                                                     const MjcfLimits& limits,
                                                     std::span<const MjcfAsset> assets) {
  InstallMujocoHandlers();
  absl::flat_hash_set<std::string> names;
  for (const MjcfAsset& asset : assets) {
    const bool plain = !asset.name.empty() && asset.name != kVfsFileName &&
                       absl::c_all_of(asset.name, [](char c) {
                         return absl::ascii_islower(c) || absl::ascii_isdigit(c) || c == '_' ||
                                c == '.';
                       });
    if (!plain) {
      return absl::InvalidArgumentError(absl::StrCat(
          ToAbsl(source_name), ": asset name \"", absl::CEscape(asset.name),
          "\" is not a plain MuJoCo VFS name ([a-z0-9_.]+)"));
    }
    if (asset.content.empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat(ToAbsl(source_name), ": asset \"", asset.name, "\" is empty"));
    }
    if (!names.insert(asset.name).second) {
      return absl::InvalidArgumentError(
          absl::StrCat(ToAbsl(source_name), ": asset \"", asset.name, "\" given twice"));
    }
  }
  if (absl::Status s = CheckDocument(xml, source_name, limits, names); !s.ok()) return s;
  auto loaded = LoadXml(kVfsFileName, xml, source_name, assets);
  if (!loaded.ok()) return loaded.status();
  return Model(std::move(loaded->first), std::string(source_name), std::move(loaded->second));
}

absl::StatusOr<Model> Model::FromFile(const std::string& path) {
  InstallMujocoHandlers();
  // MuJoCo's message for a missing file is vague; check readability first.
  if (!FileExists(path)) {
    return absl::NotFoundError(absl::StrCat(path, ": cannot open MJCF file"));
  }
  auto loaded = LoadXml(path.c_str(), std::nullopt, path);
  if (!loaded.ok()) return loaded.status();
  return Model(std::move(loaded->first), path, std::move(loaded->second));
}

absl::StatusOr<Model> Model::WithGeometry(absl::FunctionRef<void(mjModel& model)> edit,
                                          std::string_view label) const {
  MjModelPtr copy;
  absl::Status s = GuardMujoco("mj_copyModel", [&] { copy.reset(mj_copyModel(nullptr, model_.get())); });
  if (!s.ok()) return s;
  if (copy == nullptr) return absl::InternalError("mj_copyModel: MuJoCo could not copy the model");
  edit(*copy);
  return Model(std::move(copy), absl::StrCat(source_name_, ToAbsl(label)), load_warning_);
}

std::optional<int> Model::JointId(std::string_view name) const { return Lookup(joint_ids_, name); }
std::optional<int> Model::BodyId(std::string_view name) const { return Lookup(body_ids_, name); }
std::optional<int> Model::SiteId(std::string_view name) const { return Lookup(site_ids_, name); }

std::string_view Model::JointName(int joint_id) const {
  CALIB_CHECK(joint_id >= 0 && joint_id < model_->njnt);
  return NameOf(*model_, mjOBJ_JOINT, joint_id);
}
std::string_view Model::BodyName(int body_id) const {
  CALIB_CHECK(body_id >= 0 && body_id < model_->nbody);
  return NameOf(*model_, mjOBJ_BODY, body_id);
}
std::string_view Model::SiteName(int site_id) const {
  CALIB_CHECK(site_id >= 0 && site_id < model_->nsite);
  return NameOf(*model_, mjOBJ_SITE, site_id);
}

JointType Model::GetJointType(int joint_id) const {
  CALIB_CHECK(joint_id >= 0 && joint_id < model_->njnt);
  return static_cast<JointType>(model_->jnt_type[joint_id]);
}

JointRange Model::GetJointRange(int joint_id) const {
  CALIB_CHECK(joint_id >= 0 && joint_id < model_->njnt);
  if (!model_->jnt_limited[joint_id]) return JointRange{};
  return JointRange{.limited = true,
                    .lower = model_->jnt_range[2 * joint_id],
                    .upper = model_->jnt_range[2 * joint_id + 1]};
}

int Model::JointBodyId(int joint_id) const {
  CALIB_CHECK(joint_id >= 0 && joint_id < model_->njnt);
  return model_->jnt_bodyid[joint_id];
}

int Model::JointQposAddress(int joint_id) const {
  CALIB_CHECK(joint_id >= 0 && joint_id < model_->njnt);
  return model_->jnt_qposadr[joint_id];
}

absl::StatusOr<MjDataPtr> Model::MakeData() const {
  MjDataPtr data;
  absl::Status status = GuardMujoco(absl::StrCat(source_name_, ": mj_makeData"),
                                    [&] { data.reset(mj_makeData(model_.get())); });
  if (!status.ok()) return status;
  if (data == nullptr) {
    return absl::InternalError(absl::StrCat(source_name_, ": mj_makeData returned null"));
  }
  return data;
}

absl::StatusOr<BuiltinModelPaths> FindBuiltinModel(std::string_view models_dir,
                                                   std::string_view name) {
  if (!IsPlainName(name)) {
    return absl::InvalidArgumentError(
        absl::StrCat("built-in model name \"", ToAbsl(name),
                     "\" is not a plain name ([A-Za-z0-9_-]+, not starting with '-')"));
  }
  BuiltinModelPaths paths;
  paths.dir =
      models_dir.empty() ? std::string(name) : absl::StrCat(ToAbsl(models_dir), "/", ToAbsl(name));
  paths.mjcf_path = absl::StrCat(paths.dir, "/hand.xml");
  paths.config_path = absl::StrCat(paths.dir, "/robot.json");
  for (const std::string* path : {&paths.mjcf_path, &paths.config_path}) {
    if (!FileExists(*path)) {
      return absl::NotFoundError(
          absl::StrCat("built-in model \"", ToAbsl(name), "\": cannot open ", *path));
    }
  }
  return paths;
}

absl::StatusOr<std::string> ReadFileToString(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat(path, ": cannot open file"));
  std::ostringstream contents;
  contents << in.rdbuf();
  if (in.bad()) return absl::InternalError(absl::StrCat(path, ": read error"));
  return contents.str();
}

}  // namespace calib
