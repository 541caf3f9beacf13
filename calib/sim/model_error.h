// Model error for the session simulator: the true hand's kinematics, which
// differ from the nominal MJCF the user brings.
//
// Purpose: no real hand matches its MJCF. Machining and assembly move each
// link's origin by fractions of a millimetre and tilt each joint axis by
// fractions of a degree, so a calibration that trusts the nominal model
// mispredicts markers by more than the mocap noise. TrueHand builds that
// true hand as a copy of the nominal composed model (Model::WithGeometry, no
// recompile) with four independent, documented perturbations; the simulator
// generates everything kinematic (markers, extension tips, fingertip
// contacts) from it while the robot config it returns stays the nominal one.
//
// What moves (every "moving body" is a body with a sensor joint):
//   body_position_sigma_m      mjModel body_pos of each moving body (its
//                              origin in its parent's frame), per axis;
//   axis_tilt_sigma_rad        jnt_axis of each hinge sensor joint, rotated
//                              by a small rotation about two unit vectors
//                              perpendicular to it (sigma per component, so
//                              the tilt angle is sqrt(2) sigma rms), unit;
//   joint_position_sigma_m     jnt_pos (the anchor, body frame) of each hinge
//                              sensor joint, perpendicular to its axis, per
//                              component (a shift along the axis changes
//                              nothing);
//   fingertip_position_sigma_m site_pos of each fingertip site
//                              (FingertipSiteName), per axis, in its body's
//                              frame.
// Extension bodies and marker sites are not moved here: extensions are
// machined parts measured in the robot config, and marker sites have their
// own perturbation (SiteOptions). Both ride on the moved bodies.
//
// Determinism: each knob draws from its own streams of the seed (rng.h),
// one per element name: "model.body/<body>", "model.axis/<joint>",
// "model.joint_pos/<joint>", "model.fingertip/<fingertip>". Turning one knob
// on leaves the others' draws unchanged, and with a knob at 0 its elements
// keep their nominal values bit for bit.
//
// Example:
//   ModelErrorTruth truth;
//   absl::StatusOr<ComposedModel> true_hand =
//       TrueHand(nominal, ModelErrorOptions::Reference(), /*seed=*/7, &truth);
#ifndef CALIB_CALIB_SIM_MODEL_ERROR_H_
#define CALIB_CALIB_SIM_MODEL_ERROR_H_

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "calib/compose.h"

namespace calib::sim {

struct ModelErrorOptions {
  // All 0: the true hand is the nominal one (the default; simulations made
  // before these knobs existed are reproduced byte for byte).
  double body_position_sigma_m = 0;
  double axis_tilt_sigma_rad = 0;
  double joint_position_sigma_m = 0;
  double fingertip_position_sigma_m = 0;

  // The reference sizes of issue 13's test case: 0.3 mm per axis on every
  // moving body and fingertip, 0.5 deg per perpendicular component of each
  // axis (0.71 deg rms tilt), joint anchors left in place (an anchor shift is
  // nearly a body shift at the angles a hand moves through, and the issue's
  // case has none). The nominal model then mispredicts the built-in hand's
  // markers at the true angles and sites by 1.55 mm rms (3D; 0.9 mm per
  // axis, against 0.5 mm of mocap noise per axis): 1.19 mm on the
  // hand-placed markers, 2.5 mm on the extension tips 10 cm out (tracking
  // sessions of 30 s, seeds 7 and 11-14; tilts alone give 1.14 mm, body
  // offsets alone 1.07 mm).
  static ModelErrorOptions Reference();

  // True when any knob is non-zero.
  bool any() const;

  // OK, or INVALID_ARGUMENT naming the field, its value and the rule (each
  // in [0, 0.01] m; the tilt in [0, 0.1] rad, 5.7 deg: beyond that it is not
  // a small model error).
  absl::Status Validate() const;
};

// One sensor joint's axis line, nominal and true, in the joint's body frame.
struct JointAxisTruth {
  std::string joint;
  Eigen::Vector3d nominal_axis = Eigen::Vector3d::UnitZ();  // unit
  Eigen::Vector3d true_axis = Eigen::Vector3d::UnitZ();     // unit
  Eigen::Vector3d nominal_position_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d true_position_m = Eigen::Vector3d::Zero();
};

// An offset applied to one element (body_pos or fingertip site_pos), in the
// frame that element's position is expressed in.
struct PositionOffset {
  std::string name;  // body name, or fingertip name (spec.fingertips)
  Eigen::Vector3d offset_m = Eigen::Vector3d::Zero();
};

struct ModelErrorTruth {
  std::vector<JointAxisTruth> joints;      // spec.sensors order
  std::vector<PositionOffset> bodies;      // moving bodies, in sensor-joint order, once each
  std::vector<PositionOffset> fingertips;  // spec.fingertips order
};

// The true hand: a copy of `nominal` with the options' perturbations drawn
// for `seed`, labelled "<source> (true hand)". When `truth` is not null it
// receives what was applied (zeros for knobs that are off). Errors:
// INVALID_ARGUMENT for invalid options; INTERNAL if MuJoCo cannot copy the
// model.
absl::StatusOr<ComposedModel> TrueHand(const ComposedModel& nominal,
                                       const ModelErrorOptions& options, uint64_t seed,
                                       ModelErrorTruth* truth);

}  // namespace calib::sim

#endif  // CALIB_CALIB_SIM_MODEL_ERROR_H_
