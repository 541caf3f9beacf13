#include "calib/sim/loop_closure.h"

#include <cmath>
#include <cstdlib>
#include <string>

#include "calib/robot_spec_proto.h"
#include "calib/testing/builtin_hand.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace calib::sim {
namespace {

class LoopClosureTest : public ::testing::TestWithParam<const char*> {
 protected:
  static void SetUpTestSuite() { composed_ = &::calib::testing::BuiltinHand(); }
  static const ComposedModel* composed_;
};
const ComposedModel* LoopClosureTest::composed_ = nullptr;

TEST_P(LoopClosureTest, KeepsTheFingertipsTouchingThroughVariedPoses) {
  const std::string finger = GetParam();
  LoopClosureOptions options;  // 60 s, 0.5 mm bound
  auto loop = GenerateLoopClosureMotion(*composed_, "th", finger, options, 5);
  ASSERT_TRUE(loop.ok()) << loop.status();
  const JointTrajectory& motion = loop->trajectory;
  ASSERT_EQ(motion.num_joints(), composed_->num_sensors());
  EXPECT_GE(motion.duration_s(), options.duration_s);

  auto data = composed_->model.MakeData();
  ASSERT_TRUE(data.ok());
  const RobotSpec& spec = composed_->spec;
  const int ti = spec.FingertipIndex("th"), fi = spec.FingertipIndex(finger);
  const int n = composed_->num_sensors();
  Eigen::VectorXd seen_lo = Eigen::VectorXd::Constant(n, 1e9),
                  seen_hi = Eigen::VectorXd::Constant(n, -1e9);
  double max_gap = 0;
  Eigen::VectorXd q;
  // Between the solved samples too: 3 ms steps never line up with 10 ms ones.
  for (double t = 0; t <= options.duration_s; t += 0.003) {
    motion.AnglesAt(t, &q);
    // Measured independently: site positions from MuJoCo at the pose.
    for (int i = 0; i < n; ++i) (*data)->qpos[composed_->sensor_qpos_addresses[i]] = q[i];
    mj_kinematics(&composed_->model.mj(), data->get());
    const Eigen::Vector3d a((*data)->site_xpos +
                            3 * composed_->model.SiteId("fingertip:th").value());
    const Eigen::Vector3d b((*data)->site_xpos +
                            3 * composed_->model.SiteId("fingertip:" + finger).value());
    const double gap =
        std::abs((a - b).norm() - spec.fingertips[ti].radius_m - spec.fingertips[fi].radius_m);
    max_gap = std::max(max_gap, gap);
    for (int i = 0; i < n; ++i) {
      const JointRange r = composed_->model.GetJointRange(composed_->sensor_joint_ids[i]);
      ASSERT_GE(q[i], r.lower);
      ASSERT_LE(q[i], r.upper);
      seen_lo[i] = std::min(seen_lo[i], q[i]);
      seen_hi[i] = std::max(seen_hi[i], q[i]);
    }
  }
  std::printf(
      "th-%s: max contact error %.4f mm between samples, %.6f mm at the solved samples "
      "(rms %.6f mm)\n",
      finger.c_str(), max_gap * 1e3, loop->max_contact_error_m * 1e3,
      loop->rms_contact_error_m * 1e3);
  EXPECT_LT(max_gap, options.contact_tolerance_m);
  // Smooth: speeds (from the interpolant) and accelerations (differenced at
  // 1 kHz) stay those of a hand, not of a solver jumping between solutions.
  double max_speed = 0, max_acceleration = 0;
  Eigen::VectorXd v, v_previous = motion.VelocitiesAt(0);
  for (double t = 1e-3; t <= options.duration_s; t += 1e-3) {
    motion.VelocitiesAt(t, &v);
    max_speed = std::max(max_speed, v.cwiseAbs().maxCoeff());
    const double acc = (v - v_previous).cwiseAbs().maxCoeff() / 1e-3;
    max_acceleration = std::max(max_acceleration, acc);
    v_previous = v;
  }
  std::printf("  max joint speed %.2f rad/s, max acceleration %.1f rad/s^2\n", max_speed,
              max_acceleration);
  EXPECT_LT(max_speed, 3.0);
  EXPECT_LT(max_acceleration, 60.0);
  std::printf("  motion scale %.2f\n", loop->motion_scale);
  // The thumb moves through a meaningful part of its range.
  double covered_sum = 0;
  for (const char* name : {"THJ5", "THJ4", "THJ3", "THJ2", "THJ1"}) {
    const int i = spec.SensorIndex(name);
    const JointRange r = composed_->model.GetJointRange(composed_->sensor_joint_ids[i]);
    const double covered = (seen_hi[i] - seen_lo[i]) / (r.upper - r.lower);
    std::printf("  %s covers %.0f%% of its range\n", name, covered * 100);
    covered_sum += covered;
  }
  EXPECT_GT(covered_sum / 5, 0.15);
  for (const auto& [j1, j2] : CoupledJointPairs(spec)) {
    for (double t = 0; t <= options.duration_s; t += 0.0371) {
      motion.AnglesAt(t, &q);
      ASSERT_LE(q[j1], q[j2]);
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Fingers, LoopClosureTest, ::testing::Values("ff", "mf", "rf", "lf"));

// The ring finger sits at the edge of the thumb's reach; these seeds once
// lost contact (a 40-seed sweep of all four pairs now stays below 0.02 mm).
TEST_F(LoopClosureTest, RingFingerHoldsContactAcrossSeeds) {
  auto data = composed_->model.MakeData();
  ASSERT_TRUE(data.ok());
  const int ti = composed_->spec.FingertipIndex("th"), fi = composed_->spec.FingertipIndex("rf");
  for (uint64_t seed : {102, 105, 135}) {
    auto loop = GenerateLoopClosureMotion(*composed_, "th", "rf", LoopClosureOptions(), seed);
    ASSERT_TRUE(loop.ok()) << seed << ": " << loop.status();
    double worst = 0;
    for (double t = 0; t < 60; t += 0.0037) {
      worst = std::max(worst, std::abs(FingertipGap(*composed_, ti, fi,
                                                    loop->trajectory.AnglesAt(t), data->get())));
    }
    EXPECT_LT(worst, 0.05e-3) << seed;
  }
}

TEST_F(LoopClosureTest, IsDeterministicForASeed) {
  LoopClosureOptions options;
  options.duration_s = 10;
  auto a = GenerateLoopClosureMotion(*composed_, "th", "mf", options, 9);
  auto b = GenerateLoopClosureMotion(*composed_, "th", "mf", options, 9);
  auto c = GenerateLoopClosureMotion(*composed_, "th", "mf", options, 10);
  ASSERT_TRUE(a.ok() && b.ok() && c.ok());
  double differs = 0;
  for (double t = 0; t < 10; t += 0.0123) {
    EXPECT_EQ(a->trajectory.AnglesAt(t), b->trajectory.AnglesAt(t));
    differs = std::max(differs, (a->trajectory.AnglesAt(t) - c->trajectory.AnglesAt(t)).norm());
  }
  EXPECT_GT(differs, 0.01);
}

TEST_F(LoopClosureTest, RejectsBadPairsAndOptions) {
  LoopClosureOptions options;
  EXPECT_EQ(GenerateLoopClosureMotion(*composed_, "th", "th", options, 1).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(GenerateLoopClosureMotion(*composed_, "th", "xx", options, 1).status().code(),
            absl::StatusCode::kInvalidArgument);
  options.sample_rate_hz = 1;
  auto bad = GenerateLoopClosureMotion(*composed_, "th", "ff", options, 1);
  EXPECT_THAT(std::string(bad.status().message()), ::testing::HasSubstr("sample_rate_hz = 1"));
}

TEST_F(LoopClosureTest, RejectsAPairThatCannotTouch) {
  // A "fingertip" a metre beyond the first finger's tip: the thumb cannot
  // get there.
  RobotSpec spec = composed_->spec;
  FingertipSpec far = spec.fingertips[spec.FingertipIndex("ff")];
  far.name = "far";
  far.position_m.z() = 1.0;
  spec.fingertips.push_back(far);
  auto composed =
      ComposeModelFromFile(::calib::testing::ModelsDir() + "/shadow_hand/hand.xml", spec, {});
  ASSERT_TRUE(composed.ok()) << composed.status();
  auto loop = GenerateLoopClosureMotion(*composed, "th", "far", LoopClosureOptions(), 1);
  ASSERT_FALSE(loop.ok());
  EXPECT_EQ(loop.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(std::string(loop.status().message()), ::testing::HasSubstr("cannot reach contact"));
}

}  // namespace
}  // namespace calib::sim
