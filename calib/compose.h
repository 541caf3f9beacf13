// Model composition: a user's unmodified MJCF plus the robot config's markers,
// extensions and fingertips, compiled into the one model calib computes with.
//
// MuJoCo 2.2 has no mjSpec, so ComposeModel edits the MJCF as XML (tinyxml2)
// before MuJoCo loads it:
//  * one site "marker:<id>" per marker, in the marker's body at position_m;
//  * one child body "ext:<name>" per extension, in the extension's body, with
//    a thin capsule geom from base_m to tip_m (tiny mass, so the model
//    compiles) and a site "ext_tip:<name>" at the tip;
//  * one site "fingertip:<name>" per fingertip, at the fingertip's centre.
// Calibration needs kinematics only, so a mesh asset whose file is not
// supplied is dropped together with every geom using it (and a texture whose
// file is missing together with the material references to it); each drop is
// reported in ComposedModel::dropped.
//
// Errors never exit the process: they are absl::Status values naming the
// source (file or label), the line in the user's document (for errors MuJoCo
// reports on an element calib added, the element's origin instead) and the
// cause, e.g.
//   "hand.xml:42: MJCF rejected by MuJoCo: ... unrecognized attribute: 'foo'"
//   "robot config: marker \"ff_mid\" names body \"ffmidle\", which the MJCF
//    (hand.xml) does not have"
//
// Example:
//   absl::StatusOr<RobotSpec> spec = RobotSpecFromJsonFile("models/shadow_hand/robot.json");
//   absl::StatusOr<ComposedModel> composed =
//       ComposeModelFromFile("models/shadow_hand/hand.xml", *spec, {});
//   auto data = composed->model.MakeData();
//   Eigen::Matrix3Xd markers;
//   composed->MarkerPositions(angles_rad, true_sites_in_body, data->get(), &markers);
#ifndef CALIB_CALIB_COMPOSE_H_
#define CALIB_CALIB_COMPOSE_H_

#include <mujoco/mujoco.h>

#include <Eigen/Core>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "calib/model.h"
#include "calib/model_bundle.h"
#include "calib/robot_spec.h"

namespace calib {

struct ComposeOptions {
  // Labels errors and the compiled Model (default: "mjcf"; the FromFile
  // variant uses the path when this is empty).
  std::string source_name = "";
  // Radius of the capsule geom that stands for an extension rod. Kinematics
  // never depend on it; it only has to compile and look right in a viewer.
  double extension_radius_m = 0.002;
  // Mass of each extension body. Small so it does not disturb the model's
  // dynamics, but above MuJoCo's mjMINVAL so the body compiles.
  double extension_mass_kg = 1e-4;
  // When false, a missing mesh or texture file is an error (NOT_FOUND)
  // instead of being dropped. (A bundle never drops: ComposeModelBundle.)
  bool drop_missing_assets = true;
  // Size caps on the composed document (includes inlined), checked before
  // MuJoCo compiles it; for ComposeModel and ComposeModelBundle.
  MjcfLimits mjcf_limits = {};
};

// A bundle file's content by its normalised name (calib/model_bundle.h), or
// an error whose message completes "<name> ...", e.g. NOT_FOUND "is not
// among the model's files".
using ModelFileLookup = std::function<absl::StatusOr<std::string_view>(const std::string& name)>;

// The compiled model and the indices calib needs into it. All index vectors
// follow the order of the RobotSpec they were built from.
struct ComposedModel {
  Model model;
  RobotSpec spec;
  // One line per dropped item, e.g. "mesh \"ff_distal\" (file
  // meshes/F1.stl not found)" or "geom \"ffdistal_visual\" (line 88): uses
  // dropped mesh \"ff_distal\"". Empty when nothing was dropped.
  std::vector<std::string> dropped;

  std::vector<int> marker_site_ids;         // spec.markers order
  std::vector<int> marker_body_ids;         // body of each marker site
  std::vector<int> extension_body_ids;      // spec.extensions order ("ext:<name>")
  std::vector<int> extension_tip_site_ids;  // "ext_tip:<name>"
  std::vector<int> fingertip_site_ids;      // spec.fingertips order
  std::vector<int> fingertip_body_ids;
  std::vector<int> sensor_joint_ids;       // spec.sensors order
  std::vector<int> sensor_qpos_addresses;  // qpos index of each sensor joint

  int num_sensors() const { return static_cast<int>(sensor_joint_ids.size()); }

  // This composition with `corrected` as its model: a copy of this->model
  // with different geometry (Model::WithGeometry), so every index above
  // still holds. The spec and the dropped list are copied.
  ComposedModel WithModel(Model corrected) const;

  // Writes the sensor joints' angles (spec.sensors order, radians) into
  // data->qpos and runs mj_kinematics. Joints without a sensor keep whatever
  // data->qpos holds (qpos0 for a fresh MakeData()). `data` must come from
  // this->model; angles_rad.size() must equal num_sensors() (debug assert).
  void SetPose(const Eigen::VectorXd& angles_rad, mjData* data) const;

  // Model-frame positions of all marker sites at the pose `angles_rad`, with
  // each site at `site_positions_in_body[i]` in its body's frame instead of
  // the compiled position. The simulator passes the TRUE positions, which
  // differ from the measured ones in the spec; pass MeasuredMarkerPositions()
  // for the compiled ones. Uses mj_kinematics and the body frames (xpos,
  // xmat), so no mjModel copy is needed. `out` is resized to 3 x markers.
  void MarkerPositions(const Eigen::VectorXd& angles_rad,
                       const std::vector<Eigen::Vector3d>& site_positions_in_body, mjData* data,
                       Eigen::Matrix3Xd* out) const;

  // Same, from the pose already computed in `data` (after SetPose or
  // mj_kinematics); does not touch data.
  void MarkerPositionsFromKinematics(const std::vector<Eigen::Vector3d>& site_positions_in_body,
                                     const mjData& data, Eigen::Matrix3Xd* out) const;

  // The spec's measured marker positions (position_m), in spec order.
  std::vector<Eigen::Vector3d> MeasuredMarkerPositions() const;

  // Model-frame fingertip centres (spec.fingertips order) from the pose in
  // `data` (after SetPose or mj_kinematics). `out` is resized to 3 x tips.
  void FingertipPositions(const mjData& data, Eigen::Matrix3Xd* out) const;
};

// Composes and compiles `mjcf` (a whole MJCF document) with `spec`. The
// document must be self-contained: <include> is an error, and every asset
// naming a file counts as not supplied (dropped, or an error if
// !options.drop_missing_assets). Errors: INVALID_ARGUMENT for malformed XML
// (with line), MuJoCo's rejection (with line), or a spec naming a body,
// joint or site the MJCF lacks, or duplicate names; NOT_FOUND for missing
// assets when they may not be dropped.
absl::StatusOr<ComposedModel> ComposeModel(absl::string_view mjcf, const RobotSpec& spec,
                                           const ComposeOptions& options);

// The document ComposeModel hands to MuJoCo: `mjcf` with the elements of
// `spec` added and missing assets dropped (listed in `dropped` when not
// null), as tinyxml2 prints it; not compiled. Errors: those ComposeModel
// reports before compiling (malformed XML, <include>, a spec naming a body
// the MJCF lacks, missing assets that may not be dropped). For inspecting a
// composition and for fuzzing the XML edits without MuJoCo.
absl::StatusOr<std::string> ComposeMjcfText(absl::string_view mjcf, const RobotSpec& spec,
                                            const ComposeOptions& options,
                                            std::vector<std::string>* dropped = nullptr);

// Same for an MJCF file from trusted local storage: <include file> is
// inlined and mesh/texture files are resolved against the file's directory
// (and <compiler meshdir/texturedir>); files that exist are kept. Errors as
// above, plus NOT_FOUND if `path` or an included file cannot be read.
absl::StatusOr<ComposedModel> ComposeModelFromFile(const std::string& path, const RobotSpec& spec,
                                                   const ComposeOptions& options);

// Composes and compiles a model bundle (the main document and the files it
// names, calib/model_bundle.h) with `spec`. Includes are inlined from the
// bundle and assets handed to MuJoCo through its VFS under flat names, so no
// file is read from disk. Every reference that does not resolve (refused as
// absolute or "..", or not among the bundle's files) is listed in one
// INVALID_ARGUMENT, each with its file, line, element and attribute:
//   "hand.xml: 2 file references do not resolve: hand.xml:12: <mesh
//    file="F1.stl">: "meshes/F1.stl" is not among the model's files ...;
//    parts.xml:3: <include file="../x.xml"> refers to "../x.xml", outside
//    the model's directory ..."
// Nothing is dropped. Other errors as ComposeModel's. `bundle` should have
// passed CheckModelBundle (names, sizes); its source name is
// options.source_name or bundle.main_name.
absl::StatusOr<ComposedModel> ComposeModelBundle(const ModelBundle& bundle, const RobotSpec& spec,
                                                 const ComposeOptions& options);

// Reads the MJCF file `path` and every file it refers to (includes
// recursively, meshes, textures, hfields, skins), resolved as MuJoCo 2.2
// does relative to the file's directory (calib/model_bundle.h), into a
// bundle named as ComposeModelBundle expects. The client side of
// `calibctl robot create --mjcf`. INVALID_ARGUMENT listing every reference
// that is refused or cannot be read (all of them, not the first), or the
// bundle's CheckModelBundle problems; NOT_FOUND if `path` cannot be read.
absl::StatusOr<ModelBundle> GatherModelBundle(const std::string& path,
                                              const ModelBundleLimits& limits);

// Names of the elements ComposeModel adds.
std::string MarkerSiteName(absl::string_view marker_id);
std::string ExtensionBodyName(absl::string_view extension_name);
std::string ExtensionTipSiteName(absl::string_view extension_name);
std::string FingertipSiteName(absl::string_view fingertip_name);

}  // namespace calib

#endif  // CALIB_CALIB_COMPOSE_H_
