#include "server/model_snapshot.h"

#include <algorithm>

#include "absl/strings/str_cat.h"
#include "calib/compose.h"
#include "calib/internal/model_snapshot.pb.h"
#include "calib/model.h"

namespace calib::server {
namespace {

std::vector<const ModelBundleFile*> SortedByName(const ModelBundle& bundle) {
  std::vector<const ModelBundleFile*> sorted;
  sorted.reserve(bundle.files.size());
  for (const ModelBundleFile& file : bundle.files) sorted.push_back(&file);
  std::sort(sorted.begin(), sorted.end(),
            [](const ModelBundleFile* a, const ModelBundleFile* b) { return a->name < b->name; });
  return sorted;
}

}  // namespace

absl::StatusOr<ModelBundle> RobotModelBundle(const v1::Robot& robot, const std::string& models_dir,
                                             const ModelBundleLimits& limits) {
  switch (robot.model_case()) {
    case v1::Robot::kBuiltinModel: {
      if (robot.mjcf_files_size() > 0 || !robot.mjcf_file_name().empty()) {
        return absl::InvalidArgumentError(
            "robot.mjcf_files, robot.mjcf_file_name: only with robot.mjcf, not builtin_model");
      }
      absl::StatusOr<BuiltinModelPaths> paths = FindBuiltinModel(models_dir, robot.builtin_model());
      if (!paths.ok()) {
        return absl::InvalidArgumentError(
            absl::StrCat("robot.builtin_model: ", paths.status().message()));
      }
      // Trusted local files, read once: the snapshot is what the robot keeps.
      absl::StatusOr<ModelBundle> bundle = GatherModelBundle(paths->mjcf_path, limits);
      if (!bundle.ok()) {
        return absl::InternalError(absl::StrCat("built-in model \"", robot.builtin_model(),
                                                "\": ", bundle.status().message()));
      }
      return bundle;
    }
    case v1::Robot::kMjcf: {
      if (robot.mjcf().empty()) return absl::InvalidArgumentError("robot.mjcf is empty");
      ModelBundle bundle;
      bundle.main_name = robot.mjcf_file_name().empty() ? "robot.mjcf" : robot.mjcf_file_name();
      bundle.mjcf = robot.mjcf();
      bundle.files.reserve(robot.mjcf_files_size());
      for (const v1::ModelFile& file : robot.mjcf_files()) {
        bundle.files.push_back({file.name(), file.content()});
      }
      if (absl::Status s = CheckModelBundle(bundle, limits); !s.ok()) {
        return absl::InvalidArgumentError(absl::StrCat("robot.mjcf_files: ", s.message()));
      }
      return bundle;
    }
    case v1::Robot::MODEL_NOT_SET:
      break;
  }
  return absl::InvalidArgumentError("robot.model: set builtin_model (e.g. \"shadow_hand\") or mjcf");
}

std::string SerializeModelSnapshot(const ModelBundle& bundle) {
  internal::ModelSnapshot stored;
  stored.set_main_name(bundle.main_name);
  stored.set_mjcf(bundle.mjcf);
  for (const ModelBundleFile* file : SortedByName(bundle)) {
    v1::ModelFile* out = stored.add_files();
    out->set_name(file->name);
    out->set_content(file->content);
  }
  return stored.SerializeAsString();
}

absl::StatusOr<ModelBundle> ParseModelSnapshot(const std::string& body) {
  internal::ModelSnapshot stored;
  if (!stored.ParseFromString(body)) return absl::DataLossError("stored model snapshot is corrupt");
  ModelBundle bundle;
  bundle.main_name = stored.main_name();
  bundle.mjcf = stored.mjcf();
  for (const v1::ModelFile& file : stored.files()) {
    bundle.files.push_back({file.name(), file.content()});
  }
  return bundle;
}

v1::ModelSnapshot DescribeModelSnapshot(const ModelBundle& bundle, const std::string& sha256) {
  v1::ModelSnapshot out;
  out.set_sha256(sha256);
  auto add = [&out](const std::string& name, size_t size) {
    v1::ModelSnapshotFile* file = out.add_files();
    file->set_name(name);
    file->set_size_bytes(static_cast<int64_t>(size));
  };
  add(bundle.main_name, bundle.mjcf.size());
  for (const ModelBundleFile* file : SortedByName(bundle)) add(file->name, file->content.size());
  out.set_total_bytes(bundle.TotalBytes());
  return out;
}

absl::StatusOr<ModelBundle> LoadRobotModel(storage::Database& db, const v1::Robot& robot,
                                           const std::string& models_dir) {
  const std::string& sha256 = robot.model_snapshot().sha256();
  if (sha256.empty()) {
    // A robot from before snapshots compiles as it always did.
    if (robot.model_case() == v1::Robot::kMjcf) {
      return ModelBundle{.main_name = "robot.mjcf", .mjcf = robot.mjcf(), .files = {}};
    }
    return RobotModelBundle(robot, models_dir, {});
  }
  absl::StatusOr<std::string> body = db.GetModelSnapshot(sha256);
  if (!body.ok()) {
    return absl::DataLossError(absl::StrCat(robot.name(), ": ", body.status().message()));
  }
  absl::StatusOr<ModelBundle> bundle = ParseModelSnapshot(*body);
  if (!bundle.ok()) return bundle.status();
  if (ModelBundleSha256Hex(*bundle) != sha256) {
    return absl::DataLossError(
        absl::StrCat(robot.name(), ": stored model snapshot does not match its hash ", sha256));
  }
  return bundle;
}

}  // namespace calib::server
