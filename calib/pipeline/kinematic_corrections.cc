#include "calib/pipeline/kinematic_corrections.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>

#include "absl/strings/str_format.h"
#include "calib/check.h"

namespace calib::pipeline {
namespace {

Eigen::Vector3d LocalAxis(const mjModel& m, int jid) {
  return Eigen::Map<const Eigen::Vector3d>(m.jnt_axis + 3 * jid);
}
Eigen::Vector3d LocalAnchor(const mjModel& m, int jid) {
  return Eigen::Map<const Eigen::Vector3d>(m.jnt_pos + 3 * jid);
}

// The joint's angle as MuJoCo rotates by it (qpos - qpos0).
double HingeAngle(const mjModel& m, const mjData& d, int jid) {
  const int adr = m.jnt_qposadr[jid];
  return d.qpos[adr] - m.qpos0[adr];
}

// `v` (in the frame of joint jid's body before jid's rotation) in world
// coordinates: the body's final rotation applied to v, then the rotations
// of jid and of the hinges after it in the same body undone, last first
// (MuJoCo composes a body's joints in order, each about its world axis).
Eigen::Vector3d PreJointWorld(const mjModel& m, const mjData& d, int jid,
                              const Eigen::Vector3d& v) {
  const int body = m.jnt_bodyid[jid];
  const Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> rot(d.xmat + 9 * body);
  Eigen::Vector3d w = rot * v;
  for (int j = m.body_jntadr[body] + m.body_jntnum[body] - 1; j >= jid; --j) {
    if (m.jnt_type[j] != mjJNT_HINGE) continue;
    const Eigen::Map<const Eigen::Vector3d> axis(d.xaxis + 3 * j);
    w = Eigen::AngleAxisd(-HingeAngle(m, d, j), axis) * w;
  }
  return w;
}

// u1, u2: unit, perpendicular to a0 and to each other.
std::pair<Eigen::Vector3d, Eigen::Vector3d> PerpendicularBasis(const Eigen::Vector3d& a0) {
  Eigen::Index least = 0;
  a0.cwiseAbs().minCoeff(&least);
  const Eigen::Vector3d u1 = a0.cross(Eigen::Vector3d::Unit(least)).normalized();
  return {u1, a0.normalized().cross(u1)};
}

}  // namespace

absl::Status ModelTolerance::Validate() const {
  if (!(axis_tilt_sigma_rad > 0)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("axis_tilt_sigma_rad = %g: must be > 0", axis_tilt_sigma_rad));
  }
  if (!(axis_position_sigma_m > 0)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("axis_position_sigma_m = %g: must be > 0", axis_position_sigma_m));
  }
  return absl::OkStatus();
}

ModelTolerance EffectiveTolerance(const RobotSpec& spec, const ModelTolerance& defaults) {
  ModelTolerance out = defaults;
  if (spec.model_tolerance.axis_tilt_sigma_rad > 0) {
    out.axis_tilt_sigma_rad = spec.model_tolerance.axis_tilt_sigma_rad;
  }
  if (spec.model_tolerance.link_position_sigma_m > 0) {
    out.axis_position_sigma_m = spec.model_tolerance.link_position_sigma_m;
  }
  return out;
}

KinematicParameters DefaultKinematicParameters(const ComposedModel& composed,
                                               const ModelTolerance& tolerance) {
  const mjModel& m = composed.model.mj();
  KinematicParameters out;
  for (int k = 0; k < composed.num_sensors(); ++k) {
    const int jid = composed.sensor_joint_ids[k];
    if (m.jnt_type[jid] != mjJNT_HINGE) continue;
    const auto [u1, u2] = PerpendicularBasis(LocalAxis(m, jid));
    out.push_back({k, KinematicParameterKind::kAxisTilt, u1, tolerance.axis_tilt_sigma_rad, 1});
    out.push_back({k, KinematicParameterKind::kAxisTilt, u2, tolerance.axis_tilt_sigma_rad, 2});
    // The body's shift once, with its first sensor joint.
    bool first_in_body = true;
    for (int e = 0; e < k; ++e) {
      first_in_body &= m.jnt_bodyid[composed.sensor_joint_ids[e]] != m.jnt_bodyid[jid];
    }
    if (!first_in_body) continue;
    for (int axis = 0; axis < 3; ++axis) {
      out.push_back({k, KinematicParameterKind::kBodyShift, Eigen::Vector3d::Unit(axis),
                     tolerance.axis_position_sigma_m, axis + 1});
    }
  }
  return out;
}

std::vector<Eigen::Vector3d> ApplyKinematicCorrections(const ComposedModel& composed,
                                                       const KinematicParameters& params,
                                                       const Eigen::VectorXd& values,
                                                       mjModel* model) {
  CALIB_CHECK(values.size() == static_cast<Eigen::Index>(params.size()));
  const mjModel& nominal = composed.model.mj();
  const int n = composed.num_sensors();
  // Per joint: the un-normalised axis and the anchor, summed over its
  // parameters.
  std::vector<Eigen::Vector3d> axis(n), anchor(n), body_pos(n);
  std::vector<uint8_t> touched(n, 0);
  for (const KinematicParameter& p : params) {
    const int jid = composed.sensor_joint_ids[p.joint];
    axis[p.joint] = LocalAxis(nominal, jid);
    anchor[p.joint] = LocalAnchor(nominal, jid);
    body_pos[p.joint] = Eigen::Map<const Eigen::Vector3d>(nominal.body_pos + 3 * nominal.jnt_bodyid[jid]);
    touched[p.joint] = 1;
  }
  for (size_t i = 0; i < params.size(); ++i) {
    const KinematicParameter& p = params[i];
    std::vector<Eigen::Vector3d>& target = p.kind == KinematicParameterKind::kAxisTilt    ? axis
                                           : p.kind == KinematicParameterKind::kAxisShift ? anchor
                                                                                          : body_pos;
    target[p.joint] += values[static_cast<Eigen::Index>(i)] * p.direction;
  }
  for (int k = 0; k < n; ++k) {
    if (!touched[k]) continue;
    const int jid = composed.sensor_joint_ids[k];
    Eigen::Map<Eigen::Vector3d>(model->jnt_axis + 3 * jid) = axis[k].normalized();
    Eigen::Map<Eigen::Vector3d>(model->jnt_pos + 3 * jid) = anchor[k];
  }
  // Body positions last: a body with several sensor joints carries its
  // shift on the first, and the others must not overwrite it.
  for (const KinematicParameter& p : params) {
    if (p.kind != KinematicParameterKind::kBodyShift) continue;
    const int body = nominal.jnt_bodyid[composed.sensor_joint_ids[p.joint]];
    Eigen::Map<Eigen::Vector3d>(model->body_pos + 3 * body) = body_pos[p.joint];
  }
  std::vector<Eigen::Vector3d> derivative(params.size());
  for (size_t i = 0; i < params.size(); ++i) {
    const KinematicParameter& p = params[i];
    if (p.kind != KinematicParameterKind::kAxisTilt) {
      derivative[i] = p.direction;
      continue;
    }
    // d normalize(a) / d t = (I - a_hat a_hat') u / |a|.
    const double norm = axis[p.joint].norm();
    const Eigen::Vector3d a_hat = axis[p.joint] / norm;
    derivative[i] = (p.direction - a_hat * a_hat.dot(p.direction)) / norm;
  }
  return derivative;
}

Eigen::Vector3d KinematicColumn(const mjModel& model, const mjData& data, int joint_id,
                                KinematicParameterKind kind,
                                const Eigen::Vector3d& local_derivative, const Eigen::Vector3d& x) {
  if (kind == KinematicParameterKind::kBodyShift) {
    const int parent = model.body_parentid[model.jnt_bodyid[joint_id]];
    return Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(data.xmat + 9 * parent) *
           local_derivative;
  }
  const double q = HingeAngle(model, data, joint_id);
  const Eigen::Map<const Eigen::Vector3d> axis(data.xaxis + 3 * joint_id);
  const Eigen::Vector3d v = PreJointWorld(model, data, joint_id, local_derivative);
  if (kind == KinematicParameterKind::kAxisShift) {
    return v - Eigen::AngleAxisd(q, axis) * v;
  }
  const Eigen::Map<const Eigen::Vector3d> anchor(data.xanchor + 3 * joint_id);
  const Eigen::Vector3d omega = std::sin(q) * v + (1 - std::cos(q)) * axis.cross(v);
  return omega.cross(x - anchor);
}

absl::StatusOr<ComposedModel> CorrectedModel(const ComposedModel& composed,
                                             const KinematicParameters& params,
                                             const Eigen::VectorXd& values) {
  if (values.size() != static_cast<Eigen::Index>(params.size())) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "kinematic corrections: %d values for %d parameters", values.size(), params.size()));
  }
  absl::StatusOr<Model> model = composed.model.WithGeometry(
      [&](mjModel& m) { ApplyKinematicCorrections(composed, params, values, &m); },
      " (corrected)");
  if (!model.ok()) return model.status();
  return composed.WithModel(*std::move(model));
}

std::string KinematicParameterName(const ComposedModel& composed,
                                   const KinematicParameter& param) {
  const std::string& joint = composed.spec.sensors[param.joint].joint;
  switch (param.kind) {
    case KinematicParameterKind::kAxisTilt:
      return absl::StrFormat("%s axis tilt %d", joint, param.component);
    case KinematicParameterKind::kAxisShift:
      return absl::StrFormat("%s axis shift %d", joint, param.component);
    case KinematicParameterKind::kBodyShift: {
      const mjModel& m = composed.model.mj();
      const char* body = mj_id2name(&m, mjOBJ_BODY, m.jnt_bodyid[composed.sensor_joint_ids[param.joint]]);
      return absl::StrFormat("%s position %c", body != nullptr ? body : joint.c_str(),
                             "xyz"[std::clamp(param.component - 1, 0, 2)]);
    }
  }
  return joint;
}

MjModelPtr CopyMjModel(const mjModel& model) {
  MjModelPtr copy;
  if (!GuardMujoco("mj_copyModel", [&] { copy.reset(mj_copyModel(nullptr, &model)); }).ok()) {
    return nullptr;
  }
  return copy;
}

}  // namespace calib::pipeline
