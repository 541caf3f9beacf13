#include "calib/pipeline/hand_kinematics.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <limits>

#include "absl/strings/str_format.h"

namespace calib::pipeline {

absl::StatusOr<HandKinematics> HandKinematics::Create(const ComposedModel& composed) {
  HandKinematics k(composed);
  const Model& model = composed.model;
  const int n = composed.num_sensors();
  constexpr double kInf = std::numeric_limits<double>::infinity();
  for (int j = 0; j < n; ++j) {
    const int jid = composed.sensor_joint_ids[j];
    const JointType type = model.GetJointType(jid);
    if (type != JointType::kHinge && type != JointType::kSlide) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "joint %s carries a sensor but is not a hinge or slide joint", model.JointName(jid)));
    }
    const JointRange range = model.GetJointRange(jid);
    k.lower_.push_back(range.limited ? range.lower : -kInf);
    k.upper_.push_back(range.limited ? range.upper : kInf);
    k.is_slide_.push_back(type == JointType::kSlide);
  }
  k.joint_markers_.resize(n);
  for (size_t m = 0; m < composed.marker_body_ids.size(); ++m) {
    const int body = composed.marker_body_ids[m];
    k.marker_body_.push_back(body);
    k.marker_joints_.push_back(k.BodyJoints(body));
    for (int j : k.marker_joints_.back()) k.joint_markers_[j].push_back(static_cast<int>(m));
  }
  for (int body : composed.fingertip_body_ids) {
    k.fingertip_body_.push_back(body);
    k.fingertip_joints_.push_back(k.BodyJoints(body));
  }
  return k;
}

const std::string& HandKinematics::joint_name(int joint) const {
  return composed_->spec.sensors[joint].joint;
}

std::vector<int> HandKinematics::BodyJoints(int body) const {
  // Walk up to the world body; a sensor joint on any ancestor moves `body`.
  const mjModel& m = composed_->model.mj();
  std::vector<int> out;
  for (int b = body; b > 0; b = m.body_parentid[b]) {
    for (int j = 0; j < composed_->num_sensors(); ++j) {
      if (m.jnt_bodyid[composed_->sensor_joint_ids[j]] == b) out.push_back(j);
    }
  }
  std::sort(out.begin(), out.end());
  return out;
}

Eigen::Vector3d HandKinematics::Point(const mjData& data, int body,
                                      const Eigen::Vector3d& in_body) {
  const Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> rot(data.xmat + 9 * body);
  const Eigen::Map<const Eigen::Vector3d> pos(data.xpos + 3 * body);
  return pos + rot * in_body;
}

Eigen::Vector3d HandKinematics::JacobianColumn(const mjData& data, int joint,
                                               const Eigen::Vector3d& x) const {
  const int jid = composed_->sensor_joint_ids[joint];
  const Eigen::Map<const Eigen::Vector3d> axis(data.xaxis + 3 * jid);
  if (is_slide_[joint]) return axis;
  const Eigen::Map<const Eigen::Vector3d> anchor(data.xanchor + 3 * jid);
  return axis.cross(x - anchor);
}

absl::StatusOr<std::vector<MjDataPtr>> MakeDataPerWorker(const HandKinematics& kin,
                                                         const ThreadBudget* threads) {
  std::vector<MjDataPtr> data;
  for (int w = 0; w < MaxWorkers(threads); ++w) {
    absl::StatusOr<MjDataPtr> d = kin.composed().model.MakeData();
    if (!d.ok()) return d.status();
    data.push_back(*std::move(d));
  }
  return data;
}

}  // namespace calib::pipeline
