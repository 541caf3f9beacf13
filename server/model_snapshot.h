// A robot's model snapshot: the files its model compiles from, taken once at
// create time and stored content-addressed (storage model_snapshots), so a
// robot, its jobs, its validations and its exports always compile the same
// model, whatever happens to models/ later, and calibd never reads a path an
// uploaded model names.
//
// Example (CreateRobot):
//   absl::StatusOr<ModelBundle> bundle = RobotModelBundle(robot, models_dir, limits);
//   storage::RobotRow row{...};
//   row.model_sha256 = ModelBundleSha256Hex(*bundle);
//   row.model_snapshot = SerializeModelSnapshot(*bundle);
//   *robot.mutable_model_snapshot() = DescribeModelSnapshot(*bundle, row.model_sha256);
#ifndef CALIB_SERVER_MODEL_SNAPSHOT_H_
#define CALIB_SERVER_MODEL_SNAPSHOT_H_

#include <string>

#include "absl/status/statusor.h"
#include "calib/model_bundle.h"
#include "calib/v1/robot.pb.h"
#include "storage/database.h"

namespace calib::server {

// The model a CreateRobot request names, as a bundle: the built-in model's
// hand.xml and every file it refers to, read from `models_dir` (trusted
// local storage) now; or the uploaded `mjcf` with `mjcf_files` (named
// `mjcf_file_name`, default "robot.mjcf"). INVALID_ARGUMENT naming the field
// for an unknown built-in, or listing every problem of an uploaded bundle
// (CheckModelBundle: names, sizes, duplicates).
absl::StatusOr<ModelBundle> RobotModelBundle(const v1::Robot& robot, const std::string& models_dir,
                                             const ModelBundleLimits& limits);

// The stored form of a snapshot (calib.internal.ModelSnapshot), and back.
std::string SerializeModelSnapshot(const ModelBundle& bundle);
absl::StatusOr<ModelBundle> ParseModelSnapshot(const std::string& body);

// What GetRobot shows of a snapshot: the hash, each file's name and size
// (the main document first), the total.
v1::ModelSnapshot DescribeModelSnapshot(const ModelBundle& bundle, const std::string& sha256);

// The bundle a stored robot compiles: its snapshot (checked against its
// hash); for a robot from before snapshots, its built-in model as
// `models_dir` holds it now, or its MJCF document alone. DATA_LOSS when the
// stored snapshot is missing, corrupt or does not match its hash.
absl::StatusOr<ModelBundle> LoadRobotModel(storage::Database& db, const v1::Robot& robot,
                                           const std::string& models_dir);

}  // namespace calib::server

#endif  // CALIB_SERVER_MODEL_SNAPSHOT_H_
