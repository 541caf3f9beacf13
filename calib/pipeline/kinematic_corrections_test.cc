#include "calib/pipeline/kinematic_corrections.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <random>

#include "calib/pipeline/hand_kinematics.h"
#include "calib/testing/builtin_hand.h"

namespace calib::pipeline {
namespace {

// Every marker at `q` on `model` (which must share the hand's structure).
Eigen::Matrix3Xd Markers(const ComposedModel& hand, const mjModel& model, const Eigen::VectorXd& q,
                         const std::vector<Eigen::Vector3d>& sites, mjData* data) {
  for (int k = 0; k < hand.num_sensors(); ++k) data->qpos[hand.sensor_qpos_addresses[k]] = q[k];
  mj_kinematics(&model, data);
  Eigen::Matrix3Xd out(3, sites.size());
  for (size_t m = 0; m < sites.size(); ++m) {
    out.col(m) = HandKinematics::Point(*data, hand.marker_body_ids[m], sites[m]);
  }
  return out;
}

// The analytic columns match central differences of MuJoCo's FK on the
// corrected model, at random poses and at non-zero corrections (so the
// derivative of the normalised axis is exercised), for every parameter and
// every marker; markers the joint does not carry do not move.
TEST(KinematicCorrections, ColumnsMatchFiniteDifferences) {
  const ComposedModel& hand = testing::BuiltinHand();
  auto kin = HandKinematics::Create(hand);
  ASSERT_TRUE(kin.ok());
  KinematicParameters params = DefaultKinematicParameters(hand, {});
  ASSERT_EQ(params.size(), 5u * hand.num_sensors());  // all hinges, one per body
  // And anchor shifts (not among the defaults) of two joints.
  for (int k : {1, 5}) {
    params.push_back({k, KinematicParameterKind::kAxisShift, params[2 * 0].direction, 0.0005, 1});
    const int jid = hand.sensor_joint_ids[k];
    const Eigen::Map<const Eigen::Vector3d> a(hand.model.mj().jnt_axis + 3 * jid);
    params.back().direction = a.unitOrthogonal();
  }
  MjModelPtr model = CopyMjModel(hand.model.mj());
  ASSERT_NE(model, nullptr);
  auto data = hand.model.MakeData();
  ASSERT_TRUE(data.ok());
  std::mt19937_64 rng(3);
  std::normal_distribution<double> gauss(0, 1);
  Eigen::VectorXd values(params.size());
  for (size_t i = 0; i < params.size(); ++i) values[i] = 2 * params[i].prior_sigma * gauss(rng);
  const std::vector<Eigen::Vector3d> sites = hand.MeasuredMarkerPositions();
  double worst = 0, largest = 0;
  for (int trial = 0; trial < 3; ++trial) {
    Eigen::VectorXd q(kin->num_joints());
    for (int k = 0; k < q.size(); ++k) {
      q[k] = std::uniform_real_distribution<double>(kin->lower(k), kin->upper(k))(rng);
    }
    const std::vector<Eigen::Vector3d> local =
        ApplyKinematicCorrections(hand, params, values, model.get());
    const Eigen::Matrix3Xd x = Markers(hand, *model, q, sites, data->get());
    std::vector<Eigen::Matrix3Xd> analytic(params.size());
    for (size_t i = 0; i < params.size(); ++i) {
      analytic[i].setZero(3, x.cols());
      const int jid = hand.sensor_joint_ids[params[i].joint];
      for (int m : kin->joint_markers(params[i].joint)) {
        analytic[i].col(m) =
            KinematicColumn(*model, **data, jid, params[i].kind, local[i], x.col(m));
      }
    }
    for (size_t i = 0; i < params.size(); ++i) {
      constexpr double h = 1e-7;
      Eigen::VectorXd plus = values, minus = values;
      plus[i] += h, minus[i] -= h;
      ApplyKinematicCorrections(hand, params, plus, model.get());
      const Eigen::Matrix3Xd xp = Markers(hand, *model, q, sites, data->get());
      ApplyKinematicCorrections(hand, params, minus, model.get());
      const Eigen::Matrix3Xd xm = Markers(hand, *model, q, sites, data->get());
      const Eigen::Matrix3Xd numeric = (xp - xm) / (2 * h);
      worst = std::max(worst, (numeric - analytic[i]).cwiseAbs().maxCoeff());
      largest = std::max(largest, numeric.cwiseAbs().maxCoeff());
    }
  }
  // Columns are ~0.01-0.1 m/rad; central differences agree to ~1e-8.
  EXPECT_GT(largest, 0.01);
  EXPECT_LT(worst, 1e-6) << "largest column entry " << largest;
}

// Zero corrections leave the model as it was; a tilt moves the axis by the
// tilt angle and keeps it unit; the corrected model is a copy.
TEST(KinematicCorrections, CorrectedModelTiltsTheAxis) {
  const ComposedModel& hand = testing::BuiltinHand();
  const KinematicParameters params = DefaultKinematicParameters(hand, {});
  Eigen::VectorXd values = Eigen::VectorXd::Zero(params.size());
  absl::StatusOr<ComposedModel> same = CorrectedModel(hand, params, values);
  ASSERT_TRUE(same.ok()) << same.status();
  for (int j = 0; j < 3 * hand.model.num_joints(); ++j) {
    EXPECT_NEAR(same->model.mj().jnt_axis[j], hand.model.mj().jnt_axis[j], 1e-15);
    EXPECT_EQ(same->model.mj().jnt_pos[j], hand.model.mj().jnt_pos[j]);
  }
  values[0] = 0.01;     // the first joint's first tilt
  values[2] = 0.0003;   // and its body's x
  absl::StatusOr<ComposedModel> tilted = CorrectedModel(hand, params, values);
  ASSERT_TRUE(tilted.ok());
  const int jid = hand.sensor_joint_ids[params[0].joint];
  const Eigen::Map<const Eigen::Vector3d> a0(hand.model.mj().jnt_axis + 3 * jid);
  const Eigen::Map<const Eigen::Vector3d> a(tilted->model.mj().jnt_axis + 3 * jid);
  EXPECT_NEAR(a.norm(), 1, 1e-12);
  EXPECT_NEAR(std::acos(a.dot(a0)), std::atan(0.01), 1e-9);
  const int body = hand.model.mj().jnt_bodyid[jid];
  const Eigen::Map<const Eigen::Vector3d> p0(hand.model.mj().body_pos + 3 * body);
  const Eigen::Map<const Eigen::Vector3d> p(tilted->model.mj().body_pos + 3 * body);
  EXPECT_NEAR(p.x() - p0.x(), 0.0003, 1e-12);
  EXPECT_NEAR((p - p0).tail<2>().norm(), 0, 1e-15);
  EXPECT_EQ(KinematicParameterName(hand, params[0]),
            hand.spec.sensors[params[0].joint].joint + " axis tilt 1");
  EXPECT_EQ(KinematicParameterName(hand, params[2]),
            std::string(hand.model.BodyName(body)) + " position x");
  absl::StatusOr<ComposedModel> wrong = CorrectedModel(hand, params, Eigen::VectorXd(3));
  EXPECT_EQ(wrong.status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(ModelTolerance, TheRobotConfigOverridesTheDefaultsItSets) {
  RobotSpec spec;
  ModelTolerance defaults;
  spec.model_tolerance.link_position_sigma_m = 0.0002;  // the tilt left at 0: default
  const ModelTolerance t = EffectiveTolerance(spec, defaults);
  EXPECT_EQ(t.axis_position_sigma_m, 0.0002);
  EXPECT_EQ(t.axis_tilt_sigma_rad, defaults.axis_tilt_sigma_rad);
  const KinematicParameters params = DefaultKinematicParameters(testing::BuiltinHand(), t);
  for (const KinematicParameter& p : params) {
    EXPECT_EQ(p.prior_sigma, p.kind == KinematicParameterKind::kAxisTilt ? t.axis_tilt_sigma_rad
                                                                         : 0.0002);
  }
}

TEST(ModelTolerance, ValidateNamesTheField) {
  ModelTolerance t;
  EXPECT_TRUE(t.Validate().ok());
  t.axis_position_sigma_m = 0;
  EXPECT_EQ(t.Validate().message(), "axis_position_sigma_m = 0: must be > 0");
}

}  // namespace
}  // namespace calib::pipeline
