#include "calib/sim/model_error.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>

#include "calib/testing/builtin_hand.h"

namespace calib::sim {
namespace {

const ComposedModel& Hand() { return ::calib::testing::BuiltinHand(); }

// Bitwise equality of one 3-vector-per-element geometry array.
bool SameBits(const mjtNum* a, const mjtNum* b, int count, int width = 3) {
  return std::memcmp(a, b, sizeof(mjtNum) * width * count) == 0;
}

struct GeometryDiff {
  bool body_pos, body_quat, jnt_axis, jnt_pos, site_pos;
};

GeometryDiff Unchanged(const mjModel& a, const mjModel& b) {
  return {SameBits(a.body_pos, b.body_pos, a.nbody), SameBits(a.body_quat, b.body_quat, a.nbody, 4),
          SameBits(a.jnt_axis, b.jnt_axis, a.njnt), SameBits(a.jnt_pos, b.jnt_pos, a.njnt),
          SameBits(a.site_pos, b.site_pos, a.nsite)};
}

ComposedModel Make(const ModelErrorOptions& options, uint64_t seed, ModelErrorTruth* truth) {
  absl::StatusOr<ComposedModel> hand = TrueHand(Hand(), options, seed, truth);
  EXPECT_TRUE(hand.ok()) << hand.status();
  return *std::move(hand);
}

TEST(ModelErrorTest, DefaultsAreOffAndKeepTheNominalBits) {
  const ModelErrorOptions off;
  EXPECT_FALSE(off.any());
  EXPECT_TRUE(ModelErrorOptions::Reference().any());
  ModelErrorTruth truth;
  const ComposedModel hand = Make(off, 7, &truth);
  const GeometryDiff same = Unchanged(hand.model.mj(), Hand().model.mj());
  EXPECT_TRUE(same.body_pos && same.body_quat && same.jnt_axis && same.jnt_pos && same.site_pos);
  EXPECT_THAT(hand.model.source_name(), ::testing::EndsWith(" (true hand)"));
  ASSERT_EQ(truth.joints.size(), Hand().spec.sensors.size());
  EXPECT_EQ(truth.joints[0].joint, Hand().spec.sensors[0].joint);
  for (const JointAxisTruth& j : truth.joints) {
    EXPECT_EQ(j.true_axis, j.nominal_axis) << j.joint;
    EXPECT_EQ(j.true_position_m, j.nominal_position_m) << j.joint;
  }
  // One moving body per sensor joint on this hand; every fingertip listed.
  EXPECT_EQ(truth.bodies.size(), Hand().spec.sensors.size());
  EXPECT_EQ(truth.fingertips.size(), Hand().spec.fingertips.size());
  for (const PositionOffset& b : truth.bodies) EXPECT_EQ(b.offset_m.norm(), 0) << b.name;
}

TEST(ModelErrorTest, ValidateNamesTheField) {
  ModelErrorOptions options;
  options.joint_position_sigma_m = -0.001;
  absl::Status s = options.Validate();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(),
              ::testing::HasSubstr("ModelErrorOptions.joint_position_sigma_m = -0.001"));
  options = {};
  options.axis_tilt_sigma_rad = 0.5;
  EXPECT_THAT(options.Validate().message(), ::testing::HasSubstr("axis_tilt_sigma_rad = 0.5"));
  options = {};
  options.fingertip_position_sigma_m = NAN;
  EXPECT_FALSE(options.Validate().ok());
  EXPECT_EQ(TrueHand(Hand(), options, 1, nullptr).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(ModelErrorTest, AxesTiltByTheConfiguredAngleAndStayUnit) {
  ModelErrorOptions options;
  options.axis_tilt_sigma_rad = 0.5 * M_PI / 180;
  ModelErrorTruth truth;
  const ComposedModel hand = Make(options, 7, &truth);
  const mjModel& m = hand.model.mj();
  double sum_sq = 0;
  for (size_t i = 0; i < truth.joints.size(); ++i) {
    const JointAxisTruth& j = truth.joints[i];
    const int id = hand.sensor_joint_ids[i];
    EXPECT_NEAR(j.true_axis.norm(), 1, 1e-12) << j.joint;
    EXPECT_EQ(j.true_axis,
              Eigen::Vector3d(m.jnt_axis[3 * id], m.jnt_axis[3 * id + 1], m.jnt_axis[3 * id + 2]))
        << j.joint;
    const double tilt = std::acos(std::min(1.0, j.true_axis.dot(j.nominal_axis)));
    EXPECT_GT(tilt, 0) << j.joint;
    sum_sq += tilt * tilt;
  }
  // Two components of 0.5 deg: 0.71 deg rms; 24 joints give it within ~30%.
  const double rms_deg = std::sqrt(sum_sq / truth.joints.size()) * 180 / M_PI;
  EXPECT_GT(rms_deg, 0.45);
  EXPECT_LT(rms_deg, 1.0);
  // Only the axes changed.
  const GeometryDiff same = Unchanged(m, Hand().model.mj());
  EXPECT_FALSE(same.jnt_axis);
  EXPECT_TRUE(same.body_pos && same.jnt_pos && same.site_pos);
}

TEST(ModelErrorTest, JointAnchorsMovePerpendicularToTheAxis) {
  ModelErrorOptions options;
  options.joint_position_sigma_m = 0.001;
  ModelErrorTruth truth;
  const ComposedModel hand = Make(options, 3, &truth);
  double sum_sq = 0;
  for (const JointAxisTruth& j : truth.joints) {
    const Eigen::Vector3d shift = j.true_position_m - j.nominal_position_m;
    EXPECT_NEAR(shift.dot(j.nominal_axis), 0, 1e-15) << j.joint;
    sum_sq += shift.squaredNorm();
  }
  // Two components of 1 mm each: 1.41 mm rms.
  EXPECT_NEAR(std::sqrt(sum_sq / truth.joints.size()), std::sqrt(2.0) * 0.001, 0.0005);
  const GeometryDiff same = Unchanged(hand.model.mj(), Hand().model.mj());
  EXPECT_FALSE(same.jnt_pos);
  EXPECT_TRUE(same.body_pos && same.jnt_axis && same.site_pos);
}

TEST(ModelErrorTest, BodyAndFingertipOffsetsMoveTheKinematics) {
  ModelErrorOptions options;
  options.body_position_sigma_m = 0.0003;
  options.fingertip_position_sigma_m = 0.0003;
  ModelErrorTruth truth;
  const ComposedModel hand = Make(options, 5, &truth);
  absl::StatusOr<MjDataPtr> true_data = hand.model.MakeData();
  absl::StatusOr<MjDataPtr> nominal_data = Hand().model.MakeData();
  ASSERT_TRUE(true_data.ok() && nominal_data.ok());
  const Eigen::VectorXd q = Eigen::VectorXd::Constant(hand.num_sensors(), 0.2);
  hand.SetPose(q, true_data->get());
  Hand().SetPose(q, nominal_data->get());
  // The wrist's parent (the forearm) does not move: the wrist's origin moves
  // by exactly its offset's length.
  const int wrist = *hand.model.BodyId("wrist");
  ASSERT_EQ(truth.bodies[0].name, "wrist");
  const Eigen::Map<const Eigen::Vector3d> wrist_true((*true_data)->xpos + 3 * wrist);
  const Eigen::Map<const Eigen::Vector3d> wrist_nominal((*nominal_data)->xpos + 3 * wrist);
  EXPECT_NEAR((wrist_true - wrist_nominal).norm(), truth.bodies[0].offset_m.norm(), 1e-12);
  EXPECT_GT(truth.bodies[0].offset_m.norm(), 0);
  // Fingertips move by their own offsets plus every body above them.
  Eigen::Matrix3Xd tips_true, tips_nominal;
  hand.FingertipPositions(**true_data, &tips_true);
  Hand().FingertipPositions(**nominal_data, &tips_nominal);
  for (int t = 0; t < tips_true.cols(); ++t) {
    EXPECT_GT((tips_true.col(t) - tips_nominal.col(t)).norm(), 1e-4) << t;
    EXPECT_LT((tips_true.col(t) - tips_nominal.col(t)).norm(), 0.01) << t;
  }
}

TEST(ModelErrorTest, EachKnobHasItsOwnStreams) {
  ModelErrorOptions body_only;
  body_only.body_position_sigma_m = 0.0003;
  ModelErrorOptions all = ModelErrorOptions::Reference();
  all.joint_position_sigma_m = 0.0003;
  ModelErrorTruth a, b, c;
  const ComposedModel hand_a = Make(body_only, 9, &a);
  const ComposedModel hand_b = Make(all, 9, &b);
  Make(all, 10, &c);
  ASSERT_EQ(a.bodies.size(), b.bodies.size());
  for (size_t i = 0; i < a.bodies.size(); ++i)
    EXPECT_EQ(a.bodies[i].offset_m, b.bodies[i].offset_m);
  EXPECT_TRUE(
      SameBits(hand_a.model.mj().body_pos, hand_b.model.mj().body_pos, hand_a.model.num_bodies()));
  // Another seed, other draws.
  EXPECT_NE(b.bodies[0].offset_m, c.bodies[0].offset_m);
  EXPECT_NE(b.joints[0].true_axis, c.joints[0].true_axis);
  EXPECT_NE(b.fingertips[0].offset_m, c.fingertips[0].offset_m);
}

}  // namespace
}  // namespace calib::sim
