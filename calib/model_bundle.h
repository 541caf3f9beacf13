// A robot model as a set of files: the main MJCF document and every file it
// refers to (included MJCF, meshes, textures, height fields, skins), each
// under the name MuJoCo 2.2 would resolve it to relative to the main file's
// directory. A bundle is what calibctl sends (`--mjcf FILE` gathers it,
// GatherModelBundle in calib/compose.h), what calibd snapshots per robot,
// and what ComposeModel compiles through MuJoCo's virtual file system, so
// that no path of the machine compiling it is ever read.
//
// How names are resolved (MuJoCo 2.2's rules, see models/README.md):
//  * <include file="x">: relative to the main file's directory, at every
//    depth (not to the including file);
//  * a mesh, skin or hfield file: <compiler meshdir> joined with the file;
//    a texture file (and a cube texture's fileright, ...): texturedir;
//    <compiler assetdir> sets both; <compiler strippath="true"> drops the
//    file's own directories first. The last <compiler> of the (included)
//    document wins, as in MuJoCo.
// The joined name is normalised ("./" and repeated '/' dropped). It must stay
// inside the main file's directory: an absolute name or a ".." is refused.
//
// Example:
//   calib::ModelBundle bundle{.main_name = "hand.xml", .mjcf = text};
//   bundle.files.push_back({"meshes/palm.stl", stl_bytes});
//   if (absl::Status s = calib::CheckModelBundle(bundle, {}); !s.ok()) return s;
//   std::string id = calib::ModelBundleSha256Hex(bundle);
#ifndef CALIB_CALIB_MODEL_BUNDLE_H_
#define CALIB_CALIB_MODEL_BUNDLE_H_

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace calib {

struct ModelBundleFile {
  std::string name;     // normalised relative name, e.g. "meshes/palm.stl"
  std::string content;  // the file's bytes
};

struct ModelBundle {
  // The main document's file name (labels errors, e.g. "hand.xml"); a plain
  // name without directories.
  std::string main_name = "model.xml";
  std::string mjcf;
  // The files the document refers to, each once, any order.
  std::vector<ModelBundleFile> files;

  // The file named `name`, or null.
  const ModelBundleFile* Find(std::string_view name) const;
  // Bytes of the main document and all files.
  int64_t TotalBytes() const;
};

// Size caps on a bundle (it may come from the network): a hand with a few
// dozen meshes of a few hundred KB each fits with room. calibd's gRPC
// message limit is kept above max_total_bytes (server/server.cc).
struct ModelBundleLimits {
  // Any one file, the main document included.
  int64_t max_file_bytes = int64_t{8} << 20;
  // The main document and all files together.
  int64_t max_total_bytes = int64_t{32} << 20;
  // Files besides the main document (MuJoCo's VFS holds 2000).
  int max_files = 500;

  // INVALID_ARGUMENT naming the field, the value and the rule (each >= 1).
  absl::Status Validate() const;
};

// The normalised form of a reference `path` (already joined with its
// compiler directory): "./a//b.stl" -> "a/b.stl". INVALID_ARGUMENT, with a
// message that completes "refers to ...", for an empty name, an absolute
// path, a backslash or NUL, or a ".." segment.
absl::StatusOr<std::string> NormalizeModelFileName(std::string_view path);

// Joins a <compiler> directory attribute value and a file attribute value as
// MuJoCo does (dir + '/' + file; an empty dir is none), then normalises.
absl::StatusOr<std::string> JoinModelFileName(std::string_view dir, std::string_view file);

// Checks what a bundle's sender controls: main_name a plain file name; the
// main document non-empty; every file name non-empty, normalised (equal to
// NormalizeModelFileName of itself), unique, not the main document's name;
// every file non-empty; the sizes within `limits`. INVALID_ARGUMENT listing
// every problem found, each naming the file, e.g.
//   "model bundle: file "../etc/passwd": refers outside the model's
//    directory (".." is not allowed); file "a.stl" is given twice"
absl::Status CheckModelBundle(const ModelBundle& bundle, const ModelBundleLimits& limits);

// SHA-256 over a canonical encoding of the bundle, lower-case hex (64
// characters): the main name and document, then the files sorted by name,
// each length-prefixed, so the order files were sent in does not matter and
// no two different bundles encode alike.
std::string ModelBundleSha256Hex(const ModelBundle& bundle);

}  // namespace calib

#endif  // CALIB_CALIB_MODEL_BUNDLE_H_
