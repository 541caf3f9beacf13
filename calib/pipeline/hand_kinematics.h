// HandKinematics: the kinematic facts the solvers need from a ComposedModel,
// precomputed once: which sensor joints move each marker and fingertip, the
// joint limits, and analytic point Jacobians from MuJoCo's kinematics.
//
// Why not mj_jacSite: the pipeline estimates the marker sites, so the points
// whose Jacobians it needs are not the compiled sites. For hinge and slide
// joints the Jacobian column of a point x is axis x (x - anchor) or the axis,
// with the axis and anchor MuJoCo computed in mj_kinematics (xaxis, xanchor).
// That is exactly what mj_jac computes, without the mj_comPos pass it needs
// (docs/design.md, "Measured costs": 2.9 us for mj_kinematics alone, 4.4 us with comPos and 16
// site Jacobians), and only for the joints that move the point, which is how
// the solvers exploit that the digits are independent given the palm.
//
// Contract: every sensor joint is a hinge or a slide (Create refuses others);
// joints without a sensor stay at the model's qpos0. The ComposedModel must
// outlive this object.
//
// Example:
//   auto kin = HandKinematics::Create(composed);
//   composed.SetPose(q, data);
//   Eigen::Vector3d x = kin->Point(*data, kin->marker_body(m), site_in_body);
//   for (int k : kin->marker_joints(m)) column = kin->JacobianColumn(*data, k, x);
#ifndef CALIB_CALIB_PIPELINE_HAND_KINEMATICS_H_
#define CALIB_CALIB_PIPELINE_HAND_KINEMATICS_H_

#include <mujoco/mujoco.h>

#include <Eigen/Core>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "calib/compose.h"
#include "calib/thread_budget.h"

namespace calib::pipeline {

class HandKinematics {
 public:
  // INVALID_ARGUMENT naming the joint when a sensor joint is not a hinge or
  // slide.
  static absl::StatusOr<HandKinematics> Create(const ComposedModel& composed);

  const ComposedModel& composed() const { return *composed_; }
  int num_joints() const { return static_cast<int>(lower_.size()); }
  int num_markers() const { return static_cast<int>(marker_body_.size()); }

  // Joint limits (radians or metres); -inf/+inf for an unlimited joint.
  double lower(int joint) const { return lower_[joint]; }
  double upper(int joint) const { return upper_[joint]; }
  const std::string& joint_name(int joint) const;

  // Body of marker m (spec.markers order) and the sensor joints (spec.sensors
  // indices, increasing) whose motion moves it.
  int marker_body(int m) const { return marker_body_[m]; }
  const std::vector<int>& marker_joints(int m) const { return marker_joints_[m]; }
  // Markers moved by sensor joint k ("distal" to it).
  const std::vector<int>& joint_markers(int k) const { return joint_markers_[k]; }

  // Fingertip f (spec.fingertips order): body and the sensor joints moving it.
  int fingertip_body(int f) const { return fingertip_body_[f]; }
  const std::vector<int>& fingertip_joints(int f) const { return fingertip_joints_[f]; }

  // Sensor joints moving body b (any body id), increasing.
  std::vector<int> BodyJoints(int body) const;

  // World (model-frame) position of the point `in_body` fixed in `body`, from
  // the pose in `data` (after mj_kinematics).
  static Eigen::Vector3d Point(const mjData& data, int body, const Eigen::Vector3d& in_body);
  // d x / d q_k at world point x, from the pose in `data`.
  Eigen::Vector3d JacobianColumn(const mjData& data, int joint, const Eigen::Vector3d& x) const;

 private:
  explicit HandKinematics(const ComposedModel& composed) : composed_(&composed) {}

  const ComposedModel* composed_;
  std::vector<double> lower_, upper_;
  std::vector<bool> is_slide_;
  std::vector<int> marker_body_, fingertip_body_;
  std::vector<std::vector<int>> marker_joints_, joint_markers_, fingertip_joints_;
};

// One mjData of kin's model per worker a ParallelFor on `threads` can use
// (MaxWorkers): mjData is per-thread scratch.
absl::StatusOr<std::vector<MjDataPtr>> MakeDataPerWorker(const HandKinematics& kin,
                                                         const ThreadBudget* threads);

}  // namespace calib::pipeline

#endif  // CALIB_CALIB_PIPELINE_HAND_KINEMATICS_H_
