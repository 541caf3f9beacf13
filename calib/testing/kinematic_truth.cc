#include "calib/testing/kinematic_truth.h"

#include <Eigen/Geometry>

#include "calib/check.h"

namespace calib::testing {

Eigen::VectorXd TrueKinematicValues(const ComposedModel& nominal,
                                    const pipeline::KinematicParameters& params,
                                    const sim::ModelErrorTruth& truth) {
  const mjModel& m = nominal.model.mj();
  absl::StatusOr<MjDataPtr> data = nominal.model.MakeData();
  CALIB_CHECK(data.ok());
  mj_kinematics(&m, data->get());  // the zero pose (qpos0)
  auto world_rot = [&](int body) {
    return Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>((*data)->xmat + 9 * body)
        .eval();
  };
  // Body offsets (in the parent's frame) in world coordinates at zero.
  std::vector<Eigen::Vector3d> offset_world(m.nbody, Eigen::Vector3d::Zero());
  for (const sim::PositionOffset& b : truth.bodies) {
    const std::optional<int> id = nominal.model.BodyId(b.name);
    CALIB_CHECK(id.has_value()) << b.name;
    offset_world[*id] = world_rot(m.body_parentid[*id]) * b.offset_m;
  }
  Eigen::VectorXd out = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(params.size()));
  for (size_t i = 0; i < params.size(); ++i) {
    const pipeline::KinematicParameter& p = params[i];
    const sim::JointAxisTruth& j = truth.joints[p.joint];
    if (p.kind == pipeline::KinematicParameterKind::kAxisTilt) {
      out[i] = j.true_axis.dot(p.direction) / j.true_axis.dot(j.nominal_axis);
      continue;
    }
    const int body = m.jnt_bodyid[nominal.sensor_joint_ids[p.joint]];
    if (p.kind == pipeline::KinematicParameterKind::kBodyShift) {
      // The body's own offset, in its parent's frame (as body_pos).
      for (const sim::PositionOffset& o : truth.bodies) {
        if (nominal.model.BodyId(o.name) == body) out[i] = o.offset_m.dot(p.direction);
      }
      continue;
    }
    Eigen::Vector3d shift_world = Eigen::Vector3d::Zero();
    for (int b = body; b > 0; b = m.body_parentid[b]) shift_world += offset_world[b];
    const Eigen::Vector3d local =
        world_rot(body).transpose() * shift_world + (j.true_position_m - j.nominal_position_m);
    out[i] = local.dot(p.direction);
  }
  return out;
}

}  // namespace calib::testing
