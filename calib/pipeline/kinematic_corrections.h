// Kinematic identification's parameters: small corrections of the sensor
// joints' axes in the nominal model, their Jacobians, and the corrected model.
//
// No real hand matches its MJCF: joint axes tilt and sit a little off where
// the drawing puts them. Per hinge sensor joint the estimation may correct
//  * its axis direction, 2 dof (kAxisTilt): the local axis becomes
//    normalize(a0 + t1 u1 + t2 u2), u1, u2 unit and perpendicular to the
//    nominal axis a0, t in radians (the tilt angle for small t);
//  * its axis location, 2 dof (kAxisShift): the local anchor becomes
//    p0 + s1 u1 + s2 u2, s in metres. A shift along the axis changes nothing
//    (the identifiability analysis finds such directions: see
//    kinematic_identifiability.h).
// "Local" is the joint's body frame before the joint's own rotation, as
// MuJoCo's jnt_axis and jnt_pos are. A translation of a whole body (the
// usual machining error) is, seen from the markers, a shift of the axis of
// the joint in that body plus a shift of what it carries: the sites absorb
// the latter, so body positions need no parameters of their own.
//
// Units: tilt in radians, shift in metres; prior sigmas likewise.
//
// Example:
//   KinematicParameters params = DefaultKinematicParameters(composed, {});
//   Eigen::VectorXd values = Eigen::VectorXd::Zero(params.size());
//   MjModelPtr model = CopyMjModel(composed.model.mj());
//   std::vector<Eigen::Vector3d> v =
//       ApplyKinematicCorrections(composed, params, values, model.get());
//   (write qpos, then) mj_kinematics(model.get(), data);
//   int jid = composed.sensor_joint_ids[params[i].joint];
//   Eigen::Vector3d dx = KinematicColumn(*model, *data, jid, params[i].kind, v[i], x);
#ifndef CALIB_CALIB_PIPELINE_KINEMATIC_CORRECTIONS_H_
#define CALIB_CALIB_PIPELINE_KINEMATIC_CORRECTIONS_H_

#include <mujoco/mujoco.h>

#include <Eigen/Core>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "calib/compose.h"

namespace calib::pipeline {

enum class KinematicParameterKind { kAxisTilt, kAxisShift };

// One correction parameter.
struct KinematicParameter {
  int joint = 0;  // sensor index (spec.sensors order)
  KinematicParameterKind kind = KinematicParameterKind::kAxisTilt;
  // Unit vector in the joint's local frame: the direction the axis tips
  // towards (tilt) or the anchor moves along (shift).
  Eigen::Vector3d direction = Eigen::Vector3d::UnitX();
  double prior_sigma = 0;  // rad (tilt) or m (shift), > 0
  int component = 1;       // 1 or 2: which of the joint's u1, u2 (names only)
};

using KinematicParameters = std::vector<KinematicParameter>;

// The model tolerance the priors come from: how far a real hand's axes may
// be from the MJCF's, 1 sigma per component.
struct ModelTolerance {
  // Default 1 deg: machined and assembled knuckles hold their axes to a
  // fraction of a degree; 1 deg leaves room and is still a real prior.
  double axis_tilt_sigma_rad = 1.0 * 3.14159265358979323846 / 180;
  // Default 0.5 mm: link lengths and knuckle positions of a hand machined to
  // 0.1-0.3 mm, with assembly play.
  double axis_position_sigma_m = 0.0005;
  // OK, or INVALID_ARGUMENT naming the field, its value and the rule (> 0).
  absl::Status Validate() const;
};

// Per hinge sensor joint, in spec.sensors order: two tilts then two shifts,
// along u1, u2 perpendicular to the nominal axis (u1 = the unit vector of
// a0 x e with e the local coordinate axis least parallel to a0, u2 = a0 x
// u1). Slide joints get none (their axis has no location).
KinematicParameters DefaultKinematicParameters(const ComposedModel& composed,
                                               const ModelTolerance& tolerance);

// Writes the nominal geometry of `composed` corrected by `values`
// (params.size()) into `model`, a copy of composed.model.mj() (same
// structure): jnt_axis and jnt_pos of every joint a parameter names; all
// other geometry is left as it is in `model`. Returns, per parameter, the
// local derivative at `values` of what it moves: d jnt_axis / d t (tilt,
// perpendicular to the corrected axis) or d jnt_pos / d s (shift), for
// KinematicColumn.
std::vector<Eigen::Vector3d> ApplyKinematicCorrections(const ComposedModel& composed,
                                                       const KinematicParameters& params,
                                                       const Eigen::VectorXd& values,
                                                       mjModel* model);

// d x / d value of a parameter of kind `kind` on MuJoCo joint `joint_id`,
// with `local_derivative` from ApplyKinematicCorrections, for a world point
// x carried by the joint (distal to it), at the pose in `data` computed
// with `model` (mj_kinematics on the corrected model). In world terms, with
// a the joint's world axis, p its anchor, q its angle and v the local
// derivative in the frame before the joint's rotation:
//   tilt:  (sin q v + (1 - cos q) a x v) x (x - p)
//   shift: v - Rot(a, q) v
// Both vanish at q = 0: a corrected axis moves nothing at the joint's zero.
Eigen::Vector3d KinematicColumn(const mjModel& model, const mjData& data, int joint_id,
                                KinematicParameterKind kind,
                                const Eigen::Vector3d& local_derivative, const Eigen::Vector3d& x);

// composed with its model corrected by `values`: the model the later stages,
// loop closure and the exported MJCF use. Errors: INTERNAL if MuJoCo cannot
// copy the model; INVALID_ARGUMENT if values.size() != params.size().
absl::StatusOr<ComposedModel> CorrectedModel(const ComposedModel& composed,
                                             const KinematicParameters& params,
                                             const Eigen::VectorXd& values);

// "FFJ3 axis tilt 1", "FFJ3 axis shift 2": for messages and the result.
std::string KinematicParameterName(const ComposedModel& composed, const KinematicParameter& param);

// A copy of an mjModel (MjModelPtr); null if MuJoCo fails to copy.
MjModelPtr CopyMjModel(const mjModel& model);

}  // namespace calib::pipeline

#endif  // CALIB_CALIB_PIPELINE_KINEMATIC_CORRECTIONS_H_
