// A compiled MuJoCo kinematic model (MJCF) of a robot, and the name lookups
// calibration needs.
//
// Model owns one immutable mjModel. It is loaded from an MJCF string (through
// an in-memory MuJoCo VFS, no temporary file) or from a file, and indexes the
// names of joints, bodies and sites once at load time.
//
// MuJoCo errors never end the process. MuJoCo reports fatal errors through
// mju_error(), whose default handler prints, waits for a key and calls
// exit(1). The first call into this file (any Model entry point, GuardMujoco()
// or InstallMujocoHandlers()) installs, once and thread-safely:
//  * an mju_user_error handler that throws a private C++ exception. Every
//    Model entry point that calls MuJoCo catches it at its boundary and
//    returns an absl::Status; GuardMujoco() does the same for any other MuJoCo
//    call you make. The exception never crosses this library's API. A MuJoCo
//    error raised outside any guard still throws, and being uncaught it
//    aborts: wrap calls that can fail (mj_makeData, anything taking untrusted
//    sizes) in GuardMujoco().
//  * an mju_user_warning handler that logs one line to stderr.
// MuJoCo 2.2 compiles models with thread-local handlers of its own, so model
// loading does not disturb these handlers.
//
// Thread safety: a Model is immutable after loading; share it freely between
// threads (const access only), with one mjData per thread (MakeData()).
//
// Example:
//   auto model = calib::Model::FromFile("models/shadow_hand/hand.xml");
//   if (!model.ok()) return model.status();
//   std::optional<int> ffj3 = model->JointId("FFJ3");
//   auto data = model->MakeData();
//   if (!data.ok()) return data.status();
//   (*data)->qpos[model->mj().jnt_qposadr[*ffj3]] = 0.5;
//   mj_kinematics(&model->mj(), data->get());
#ifndef CALIB_CALIB_MODEL_H_
#define CALIB_CALIB_MODEL_H_

#include <mujoco/mujoco.h>

#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>

#include "absl/container/flat_hash_map.h"
#include "absl/functional/function_ref.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace calib {

// Installs the MuJoCo error and warning handlers described above. Idempotent
// and thread-safe; called by every entry point of this file, so calling it
// yourself (early in main) is optional.
void InstallMujocoHandlers();

// Runs `fn`, which calls MuJoCo. Returns INTERNAL with `what` and MuJoCo's
// message if MuJoCo raised an error inside it, OK otherwise.
//   absl::Status s = calib::GuardMujoco("mj_kinematics", [&] { mj_kinematics(m, d); });
absl::Status GuardMujoco(std::string_view what, absl::FunctionRef<void()> fn);

struct MjModelDeleter {
  void operator()(mjModel* model) const { mj_deleteModel(model); }
};
struct MjDataDeleter {
  void operator()(mjData* data) const { mj_deleteData(data); }
};
using MjModelPtr = std::unique_ptr<mjModel, MjModelDeleter>;
using MjDataPtr = std::unique_ptr<mjData, MjDataDeleter>;

// Joint types, in MuJoCo's order (mjtJoint).
enum class JointType { kFree = 0, kBall = 1, kSlide = 2, kHinge = 3 };

// A joint's limits in its native unit: radians (hinge) or metres (slide).
struct JointRange {
  bool limited = false;  // false: the joint is unbounded and lower/upper are 0
  double lower = 0;
  double upper = 0;
};

// Size limits on an MJCF given as a document (it may come from the network).
// MuJoCo compiles under a process-wide lock and allocates in proportion to
// the model: a 100k-body document held that lock for 115 s and 434 MB before
// failing. Counted in the XML (tinyxml2) before MuJoCo sees it, so a document
// over a limit costs one parse. The built-in hand has 25 bodies, 29 joints and
// ~150 elements in 10 KB; these defaults leave room for 20 such hands.
struct MjcfLimits {
  int64_t max_bytes = 1 << 20;
  // <body> elements (the implicit world body not counted); a <composite>
  // counts as the product of its `count` attribute.
  int max_bodies = 1000;
  // <joint> and <freejoint> elements; a <composite> as for bodies.
  int max_joints = 1000;
  // All elements (geoms, sites, defaults, ...).
  int max_elements = 20000;
  // Memory of the arrays whose length the document declares in attributes,
  // summed (an estimate): <size> nstack, nuserdata, njmax (squared: the dense
  // constraint matrices), nconmax, nkey and nuser_* (times the element
  // count); builtin <texture> width x height (x6 for a cube); <hfield> nrow x
  // ncol. MuJoCo allocates them while compiling, and again in every mjData:
  // <size nuserdata="100000000"> alone took 5 s and 800 MB per mjData. Such
  // an attribute that is not an integer is refused. The built-in hand
  // declares none; MuJoCo's own automatic stack (~10 MB) is not counted.
  int64_t max_array_bytes = int64_t{256} << 20;

  // INVALID_ARGUMENT naming the field, the value and the rule (each >= 1).
  absl::Status Validate() const;
};

// The checks Model::FromXmlString makes before MuJoCo sees `xml`: no NUL
// byte, no attribute naming a file, within `limits`; errors as described
// there. OK does not mean MuJoCo accepts the document: malformed XML is left
// for MuJoCo to report. Cheap (one tinyxml2 parse); for refusing a document
// early and for fuzzing these checks without compiling.
absl::Status CheckMjcfDocument(std::string_view xml, std::string_view source_name,
                               const MjcfLimits& limits = {});

// A file an MJCF document names (mesh, texture, height field, skin), held in
// memory and handed to MuJoCo through its virtual file system. MuJoCo's VFS
// is flat and case-blind (it strips directories and lower-cases names), so
// `name` must be a plain VFS name: [a-z0-9_.]+, no '/', and the document's
// file attribute must be exactly this name. ComposeModel (calib/compose.h)
// renames a bundle's files so; callers rarely build these themselves.
struct MjcfAsset {
  std::string name;
  std::string_view content;  // not empty
};

class Model {
 public:
  // Parses and compiles the MJCF document `xml`. `source_name` (a file name,
  // "robots/hand-1", ...) only labels error messages. The document must be
  // self-contained: an attribute naming a file (<include file>, mesh, texture,
  // hfield, skin) is rejected, since it may come from the network and would
  // otherwise read this machine's disk. A document over one of `limits` is
  // rejected before compiling, naming the limit:
  //   "robots/x: MJCF has more than 1000 <body> elements; the limit is 1000
  //    (max_bodies)"
  // Errors: INVALID_ARGUMENT with source_name and MuJoCo's message (which
  // names the element and line), e.g.
  //   "robots/x: MJCF rejected by MuJoCo: XML Error: Schema violation:
  //    unrecognized attribute: 'foo' Element 'joint', line 12"
  // `limits` must be valid (Validate()).
  static absl::StatusOr<Model> FromXmlString(std::string_view xml, std::string_view source_name,
                                             const MjcfLimits& limits = {});

  // As FromXmlString, but an asset's file attribute may name one of
  // `assets` (and only those): MuJoCo reads them from its VFS. MuJoCo falls
  // back to the disk for a file not in its VFS, so every file attribute is
  // checked to be exactly an asset's name before MuJoCo sees the document;
  // <include> is still refused. INVALID_ARGUMENT for an asset name that is
  // not a plain VFS name, a duplicate, or an empty asset.
  static absl::StatusOr<Model> FromXmlStringWithAssets(std::string_view xml,
                                                       std::string_view source_name,
                                                       const MjcfLimits& limits,
                                                       std::span<const MjcfAsset> assets);

  // Loads an MJCF file from trusted local storage; it may include files and
  // use meshes, resolved against its directory.
  // Errors: NOT_FOUND if the file cannot be read, INVALID_ARGUMENT as above
  // (source_name is the path).
  static absl::StatusOr<Model> FromFile(const std::string& path);

  Model(Model&&) = default;
  Model& operator=(Model&&) = default;
  Model(const Model&) = delete;
  Model& operator=(const Model&) = delete;
  ~Model() = default;

  // The compiled model, for calling MuJoCo directly. Never modify it.
  const mjModel& mj() const { return *model_; }
  // Label given at load time (file path or source_name).
  const std::string& source_name() const { return source_name_; }
  // Compiler warnings MuJoCo reported while loading, or empty.
  const std::string& load_warning() const { return load_warning_; }

  int num_joints() const { return model_->njnt; }
  // Counts the world body (id 0) too, as mjModel::nbody does.
  int num_bodies() const { return model_->nbody; }
  int num_sites() const { return model_->nsite; }
  // Generalised coordinates (mjModel::nq); 1 per hinge or slide joint.
  int num_qpos() const { return model_->nq; }

  // Name lookups: the id, or nullopt if the model has no such element.
  // O(1); names are case-sensitive. The world body is "world".
  std::optional<int> JointId(std::string_view name) const;
  std::optional<int> BodyId(std::string_view name) const;
  std::optional<int> SiteId(std::string_view name) const;

  // Names by id; ids must be in range (checked with a debug assert only).
  // Unnamed elements give "".
  std::string_view JointName(int joint_id) const;
  std::string_view BodyName(int body_id) const;
  std::string_view SiteName(int site_id) const;

  // Per-joint properties; joint_id must be in [0, num_joints()).
  JointType GetJointType(int joint_id) const;
  JointRange GetJointRange(int joint_id) const;
  // Body the joint moves, and the joint's first index into qpos.
  int JointBodyId(int joint_id) const;
  int JointQposAddress(int joint_id) const;

  // A fresh mjData for this model at the reference pose (qpos0). Kinematic
  // quantities (xpos, site_xpos, ...) are valid only after mj_kinematics.
  // Errors: INTERNAL if MuJoCo cannot allocate it.
  absl::StatusOr<MjDataPtr> MakeData() const;

  // A copy of this model whose kinematic geometry `edit` changes: body_pos,
  // body_quat, jnt_pos, jnt_axis (unit), site_pos and the like, in their
  // local frames. The structure (counts, names, tree, addresses) must stay
  // as it is; the copy keeps the names and the source name (`label` is
  // appended to it, e.g. " (corrected)"). For the simulator's true hand and
  // the identified (corrected) model, so that kinematics computed with the
  // copy need no recompilation.
  // Errors: INTERNAL if MuJoCo cannot copy the model.
  absl::StatusOr<Model> WithGeometry(absl::FunctionRef<void(mjModel& model)> edit,
                                     std::string_view label) const;

 private:
  using NameIndex = absl::flat_hash_map<std::string, int>;

  Model(MjModelPtr model, std::string source_name, std::string load_warning);

  MjModelPtr model_;
  std::string source_name_;
  std::string load_warning_;
  NameIndex joint_ids_;
  NameIndex body_ids_;
  NameIndex site_ids_;
};

// Where a built-in model lives: <models_dir>/<name>/hand.xml (the MJCF) and
// <models_dir>/<name>/robot.json (its default calib.v1.RobotConfig in protobuf
// JSON). See models/README.md.
struct BuiltinModelPaths {
  std::string dir;
  std::string mjcf_path;
  std::string config_path;
};

// Resolves a built-in model by name, e.g. ("models", "shadow_hand"). `name`
// comes from the API, so it must be a plain identifier ([A-Za-z0-9_-]+, not
// starting with '-'); anything else is INVALID_ARGUMENT (no path traversal).
// NOT_FOUND if the directory or either file is missing.
absl::StatusOr<BuiltinModelPaths> FindBuiltinModel(std::string_view models_dir,
                                                   std::string_view name);

// Reads a whole file. NOT_FOUND if it cannot be opened, INTERNAL on a read
// error.
absl::StatusOr<std::string> ReadFileToString(const std::string& path);

}  // namespace calib

#endif  // CALIB_CALIB_MODEL_H_
