// Kinematic identification's parameters: small corrections of the sensor
// joints' axes in the nominal model, their Jacobians, and the corrected model.
//
// No real hand matches its MJCF: joint axes tilt and sit a little off where
// the drawing puts them. Per hinge sensor joint the estimation may correct
//  * its axis direction, 2 dof (kAxisTilt): the local axis becomes
//    normalize(a0 + t1 u1 + t2 u2), u1, u2 unit and perpendicular to the
//    nominal axis a0, t in radians (the tilt angle for small t);
//  * the position of its body, 3 dof (kBodyShift): body_pos (the body's
//    origin in its parent's frame) plus s along a unit direction of the
//    parent's frame, s in metres. The axis moves with it, and so does
//    everything the body carries: the extension, the next joints.
//  * or, instead, only its axis location (kAxisShift): the local anchor
//    becomes p0 + s u, u perpendicular to the axis (a shift along the axis
//    changes nothing; the identifiability analysis finds such directions:
//    kinematic_identifiability.h).
// "Local" is the joint's body frame before the joint's own rotation, as
// MuJoCo's jnt_axis and jnt_pos are.
//
// Why the defaults are body shifts, not anchor shifts: the usual machining
// error moves a whole link, extension included. An anchor shift moves the
// axis but leaves what the body carries in place, so representing a moved
// link with anchor shifts needs the extension-tip sites to move by the
// accumulated offsets of every link above (~0.7 mm on a finger tip at the
// issue-13 sizes), which their 0.2 mm prior forbids: the estimate came out
// biased by up to 8 posterior sigmas (engine_bench --model-error). A body
// shift is the link's own error and carries the extension along.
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

enum class KinematicParameterKind { kAxisTilt, kAxisShift, kBodyShift };

// One correction parameter.
struct KinematicParameter {
  int joint = 0;  // sensor index (spec.sensors order)
  KinematicParameterKind kind = KinematicParameterKind::kAxisTilt;
  // Unit vector: the direction the axis tips towards (tilt) or the anchor
  // moves along (axis shift), in the joint's local frame; or the direction
  // the body moves along (body shift), in its parent's frame.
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
  // Default 0.5 mm: link origins (and with them the axes) of a hand machined
  // to 0.1-0.3 mm, with assembly play; per axis of each body's position.
  double axis_position_sigma_m = 0.0005;
  // OK, or INVALID_ARGUMENT naming the field, its value and the rule (> 0).
  absl::Status Validate() const;
};

// `defaults` with the robot config's model tolerance where it sets one
// (a value > 0).
ModelTolerance EffectiveTolerance(const RobotSpec& spec, const ModelTolerance& defaults);

// Per hinge sensor joint, in spec.sensors order: two tilts along u1, u2
// perpendicular to the nominal axis (u1 = the unit vector of a0 x e with e
// the local coordinate axis least parallel to a0, u2 = a0 x u1), then three
// body shifts of its body along the parent's x, y, z (once per body when a
// body has several sensor joints). Slide joints get none.
KinematicParameters DefaultKinematicParameters(const ComposedModel& composed,
                                               const ModelTolerance& tolerance);

// Writes the nominal geometry of `composed` corrected by `values`
// (params.size()) into `model`, a copy of composed.model.mj() (same
// structure): jnt_axis and jnt_pos of every joint a parameter names; all
// other geometry is left as it is in `model`, and body_pos of every body a
// body shift names. Returns, per parameter, the local derivative at
// `values` of what it moves: d jnt_axis / d t (tilt, perpendicular to the
// corrected axis), d jnt_pos / d s or d body_pos / d s (shifts), for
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
//   tilt:        (sin q v + (1 - cos q) a x v) x (x - p)
//   axis shift:  v - Rot(a, q) v
//   body shift:  R_parent v (R_parent: the world rotation of the body's parent)
// The first two vanish at q = 0: an axis moves nothing at its joint's zero.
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
