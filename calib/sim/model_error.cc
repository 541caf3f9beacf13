#include "calib/sim/model_error.h"

#include <Eigen/Geometry>
#include <cmath>
#include <random>

#include "absl/container/flat_hash_set.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "calib/sim/rng.h"

namespace calib::sim {
namespace {

constexpr double kDegToRad = M_PI / 180.0;

absl::Status CheckSigma(const char* field, double value, double max) {
  if (std::isfinite(value) && value >= 0 && value <= max) return absl::OkStatus();
  return absl::InvalidArgumentError(
      absl::StrFormat("ModelErrorOptions.%s = %g: must be in [0, %g]", field, value, max));
}

Eigen::Vector3d Gaussian3(std::mt19937_64& rng) {
  const double x = Gaussian(rng);
  const double y = Gaussian(rng);
  const double z = Gaussian(rng);
  return {x, y, z};
}

// Two unit vectors completing the unit `axis` to a right-handed orthonormal
// basis (axis, u, v). Deterministic: built from the coordinate axis least
// aligned with `axis`.
void PerpendicularBasis(const Eigen::Vector3d& axis, Eigen::Vector3d* u, Eigen::Vector3d* v) {
  Eigen::Index least = 0;
  axis.cwiseAbs().minCoeff(&least);
  *u = axis.cross(Eigen::Vector3d::Unit(least)).normalized();
  *v = axis.cross(*u);
}

Eigen::Vector3d Get3(const mjtNum* array, int index) {
  return {array[3 * index], array[3 * index + 1], array[3 * index + 2]};
}

void Set3(const Eigen::Vector3d& value, mjtNum* array, int index) {
  for (int a = 0; a < 3; ++a) array[3 * index + a] = value[a];
}

}  // namespace

ModelErrorOptions ModelErrorOptions::Reference() {
  ModelErrorOptions options;
  options.body_position_sigma_m = 0.0003;
  options.axis_tilt_sigma_rad = 0.5 * kDegToRad;
  options.joint_position_sigma_m = 0;
  options.fingertip_position_sigma_m = 0.0003;
  return options;
}

bool ModelErrorOptions::any() const {
  return body_position_sigma_m != 0 || axis_tilt_sigma_rad != 0 || joint_position_sigma_m != 0 ||
         fingertip_position_sigma_m != 0;
}

absl::Status ModelErrorOptions::Validate() const {
  for (const absl::Status& s :
       {CheckSigma("body_position_sigma_m", body_position_sigma_m, 0.01),
        CheckSigma("axis_tilt_sigma_rad", axis_tilt_sigma_rad, 0.1),
        CheckSigma("joint_position_sigma_m", joint_position_sigma_m, 0.01),
        CheckSigma("fingertip_position_sigma_m", fingertip_position_sigma_m, 0.01)}) {
    if (!s.ok()) return s;
  }
  return absl::OkStatus();
}

absl::StatusOr<ComposedModel> TrueHand(const ComposedModel& nominal,
                                       const ModelErrorOptions& options, uint64_t seed,
                                       ModelErrorTruth* truth) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  const mjModel& m = nominal.model.mj();

  // Draw everything first, from the nominal geometry; a knob at 0 draws
  // nothing and leaves its elements' bits alone.
  ModelErrorTruth drawn;
  absl::flat_hash_set<int> moved_bodies;
  std::vector<int> body_ids;
  for (int joint_id : nominal.sensor_joint_ids) {
    const std::string joint(nominal.model.JointName(joint_id));
    JointAxisTruth axis{.joint = joint,
                        .nominal_axis = Get3(m.jnt_axis, joint_id),
                        .true_axis = Get3(m.jnt_axis, joint_id),
                        .nominal_position_m = Get3(m.jnt_pos, joint_id),
                        .true_position_m = Get3(m.jnt_pos, joint_id)};
    if (nominal.model.GetJointType(joint_id) == JointType::kHinge) {
      Eigen::Vector3d u, v;
      PerpendicularBasis(axis.nominal_axis, &u, &v);
      if (options.axis_tilt_sigma_rad > 0) {
        std::mt19937_64 rng = MakeRng(seed, "model.axis/" + joint);
        const double tilt_u = options.axis_tilt_sigma_rad * Gaussian(rng);
        const double tilt_v = options.axis_tilt_sigma_rad * Gaussian(rng);
        const Eigen::Vector3d rotation = tilt_u * u + tilt_v * v;
        const double angle = rotation.norm();
        if (angle > 0) {
          axis.true_axis =
              (Eigen::AngleAxisd(angle, rotation / angle) * axis.nominal_axis).normalized();
        }
      }
      if (options.joint_position_sigma_m > 0) {
        std::mt19937_64 rng = MakeRng(seed, "model.joint_pos/" + joint);
        const double du = options.joint_position_sigma_m * Gaussian(rng);
        const double dv = options.joint_position_sigma_m * Gaussian(rng);
        axis.true_position_m = axis.nominal_position_m + du * u + dv * v;
      }
    }
    drawn.joints.push_back(std::move(axis));

    const int body_id = nominal.model.JointBodyId(joint_id);
    if (!moved_bodies.insert(body_id).second) continue;
    body_ids.push_back(body_id);
    PositionOffset body{.name = std::string(nominal.model.BodyName(body_id))};
    if (options.body_position_sigma_m > 0) {
      std::mt19937_64 rng = MakeRng(seed, "model.body/" + body.name);
      body.offset_m = options.body_position_sigma_m * Gaussian3(rng);
    }
    drawn.bodies.push_back(std::move(body));
  }
  for (const FingertipSpec& tip : nominal.spec.fingertips) {
    PositionOffset offset{.name = tip.name};
    if (options.fingertip_position_sigma_m > 0) {
      std::mt19937_64 rng = MakeRng(seed, "model.fingertip/" + tip.name);
      offset.offset_m = options.fingertip_position_sigma_m * Gaussian3(rng);
    }
    drawn.fingertips.push_back(std::move(offset));
  }

  // Then write them into the copy.
  absl::StatusOr<Model> true_model = nominal.model.WithGeometry(
      [&](mjModel& copy) {
        for (size_t i = 0; i < drawn.joints.size(); ++i) {
          if (drawn.joints[i].true_axis != drawn.joints[i].nominal_axis)
            Set3(drawn.joints[i].true_axis, copy.jnt_axis, nominal.sensor_joint_ids[i]);
          if (drawn.joints[i].true_position_m != drawn.joints[i].nominal_position_m)
            Set3(drawn.joints[i].true_position_m, copy.jnt_pos, nominal.sensor_joint_ids[i]);
        }
        for (size_t i = 0; i < body_ids.size(); ++i) {
          if (options.body_position_sigma_m == 0) break;
          Set3(Get3(copy.body_pos, body_ids[i]) + drawn.bodies[i].offset_m, copy.body_pos,
               body_ids[i]);
        }
        for (size_t i = 0; i < drawn.fingertips.size(); ++i) {
          if (options.fingertip_position_sigma_m == 0) break;
          const int site = nominal.fingertip_site_ids[i];
          Set3(Get3(copy.site_pos, site) + drawn.fingertips[i].offset_m, copy.site_pos, site);
          // A site compiled at its body's origin is flagged "same frame" and
          // mj_kinematics would copy the body's pose, ignoring site_pos.
          copy.site_sameframe[site] = 0;
        }
      },
      " (true hand)");
  if (!true_model.ok()) return true_model.status();
  if (truth != nullptr) *truth = std::move(drawn);
  return nominal.WithModel(*std::move(true_model));
}

}  // namespace calib::sim
