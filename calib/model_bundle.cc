#include "calib/model_bundle.h"

#include <openssl/sha.h>

#include <algorithm>
#include <cstring>

#include "absl/container/flat_hash_set.h"
#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"

namespace calib {
namespace {

absl::string_view ToAbsl(std::string_view s) { return absl::string_view(s.data(), s.size()); }

// Appends a little-endian 64-bit length and then the bytes.
void AppendField(std::string* out, std::string_view bytes) {
  uint64_t n = bytes.size();
  for (int i = 0; i < 8; ++i) out->push_back(static_cast<char>((n >> (8 * i)) & 0xff));
  out->append(bytes.data(), bytes.size());
}

}  // namespace

const ModelBundleFile* ModelBundle::Find(std::string_view name) const {
  for (const ModelBundleFile& file : files) {
    if (file.name == name) return &file;
  }
  return nullptr;
}

int64_t ModelBundle::TotalBytes() const {
  int64_t total = static_cast<int64_t>(mjcf.size());
  for (const ModelBundleFile& file : files) total += static_cast<int64_t>(file.content.size());
  return total;
}

absl::Status ModelBundleLimits::Validate() const {
  for (auto [field, value] : {std::pair<const char*, int64_t>{"max_file_bytes", max_file_bytes},
                              {"max_total_bytes", max_total_bytes},
                              {"max_files", max_files}}) {
    if (value < 1) {
      return absl::InvalidArgumentError(absl::StrCat(field, " is ", value, "; must be >= 1"));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<std::string> NormalizeModelFileName(std::string_view path) {
  if (path.empty()) return absl::InvalidArgumentError("an empty file name");
  if (path.find('\0') != std::string_view::npos || path.find('\\') != std::string_view::npos) {
    return absl::InvalidArgumentError(
        absl::StrCat("\"", absl::CEscape(ToAbsl(path)),
                     "\", which holds a NUL or backslash (use '/' between directories)"));
  }
  if (path.front() == '/') {
    return absl::InvalidArgumentError(absl::StrCat(
        "\"", ToAbsl(path), "\", an absolute path (names are relative to the model's directory)"));
  }
  std::vector<absl::string_view> kept;
  for (absl::string_view segment : absl::StrSplit(ToAbsl(path), '/', absl::SkipEmpty())) {
    if (segment == ".") continue;
    if (segment == "..") {
      return absl::InvalidArgumentError(absl::StrCat(
          "\"", ToAbsl(path), "\", outside the model's directory (\"..\" is not allowed)"));
    }
    kept.push_back(segment);
  }
  if (kept.empty()) return absl::InvalidArgumentError(absl::StrCat("\"", ToAbsl(path), "\", a directory"));
  return absl::StrJoin(kept, "/");
}

absl::StatusOr<std::string> JoinModelFileName(std::string_view dir, std::string_view file) {
  // An absolute file ignores the directory in MuJoCo; it is refused here.
  if (dir.empty() || (!file.empty() && file.front() == '/')) return NormalizeModelFileName(file);
  return NormalizeModelFileName(absl::StrCat(ToAbsl(dir), "/", ToAbsl(file)));
}

absl::Status CheckModelBundle(const ModelBundle& bundle, const ModelBundleLimits& limits) {
  std::vector<std::string> problems;
  const bool plain_main = !bundle.main_name.empty() &&
                          bundle.main_name.find_first_of(std::string_view("/\\\0", 3)) ==
                              std::string::npos &&
                          bundle.main_name != "." && bundle.main_name != "..";
  if (!plain_main) {
    problems.push_back(absl::StrCat("main file name \"", absl::CEscape(bundle.main_name),
                                    "\" is not a plain file name"));
  }
  if (bundle.mjcf.empty()) problems.push_back("the main MJCF document is empty");
  auto check_size = [&](const std::string& name, size_t size) {
    if (static_cast<int64_t>(size) > limits.max_file_bytes) {
      problems.push_back(absl::StrCat("file \"", absl::CEscape(name), "\" is ", size,
                                      " bytes; the limit is ", limits.max_file_bytes,
                                      " bytes per file (max_file_bytes)"));
    }
  };
  check_size(bundle.main_name, bundle.mjcf.size());
  if (static_cast<int64_t>(bundle.files.size()) > limits.max_files) {
    problems.push_back(absl::StrCat(bundle.files.size(), " files; the limit is ", limits.max_files,
                                    " (max_files)"));
  }
  absl::flat_hash_set<std::string> seen;
  for (const ModelBundleFile& file : bundle.files) {
    const std::string shown = absl::StrCat("file \"", absl::CEscape(file.name), "\"");
    absl::StatusOr<std::string> normal = NormalizeModelFileName(file.name);
    if (!normal.ok()) {
      problems.push_back(absl::StrCat(shown, ": refers to ", normal.status().message()));
    } else if (*normal != file.name) {
      problems.push_back(absl::StrCat(shown, ": not in normal form (send it as \"", *normal, "\")"));
    }
    if (file.name == bundle.main_name) {
      problems.push_back(absl::StrCat(shown, " has the main document's name"));
    }
    if (!seen.insert(file.name).second) problems.push_back(absl::StrCat(shown, " is given twice"));
    if (file.content.empty()) problems.push_back(absl::StrCat(shown, " is empty"));
    check_size(file.name, file.content.size());
  }
  if (const int64_t total = bundle.TotalBytes(); total > limits.max_total_bytes) {
    problems.push_back(absl::StrCat("the model's files total ", total, " bytes; the limit is ",
                                    limits.max_total_bytes, " bytes (max_total_bytes)"));
  }
  if (problems.empty()) return absl::OkStatus();
  return absl::InvalidArgumentError(
      absl::StrCat("model bundle: ", absl::StrJoin(problems, "; ")));
}

std::string ModelBundleSha256Hex(const ModelBundle& bundle) {
  std::vector<const ModelBundleFile*> sorted;
  sorted.reserve(bundle.files.size());
  for (const ModelBundleFile& file : bundle.files) sorted.push_back(&file);
  std::sort(sorted.begin(), sorted.end(),
            [](const ModelBundleFile* a, const ModelBundleFile* b) { return a->name < b->name; });
  std::string encoded = "calib-model-bundle-v1";
  encoded.push_back('\0');
  AppendField(&encoded, bundle.main_name);
  AppendField(&encoded, bundle.mjcf);
  AppendField(&encoded, std::to_string(sorted.size()));
  for (const ModelBundleFile* file : sorted) {
    AppendField(&encoded, file->name);
    AppendField(&encoded, file->content);
  }
  unsigned char digest[SHA256_DIGEST_LENGTH];
  SHA256(reinterpret_cast<const unsigned char*>(encoded.data()), encoded.size(), digest);
  return absl::BytesToHexString(
      absl::string_view(reinterpret_cast<const char*>(digest), sizeof(digest)));
}

}  // namespace calib
