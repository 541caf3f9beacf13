#include "calib/sim/motion.h"

#include <cmath>
#include <cstdlib>
#include <memory>
#include <string>

#include "calib/robot_spec_proto.h"
#include "calib/testing/builtin_hand.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace calib::sim {
namespace {

constexpr double kDeg = M_PI / 180;

class MotionTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() { composed_ = &::calib::testing::BuiltinHand(); }
  static const ComposedModel* composed_;
};
const ComposedModel* MotionTest::composed_ = nullptr;

TEST_F(MotionTest, IsDeterministicForASeed) {
  MotionOptions options;
  options.duration_s = 120;
  auto a = GenerateTrackingMotion(*composed_, options, 11);
  auto b = GenerateTrackingMotion(*composed_, options, 11);
  auto c = GenerateTrackingMotion(*composed_, options, 12);
  ASSERT_TRUE(a.ok() && b.ok() && c.ok());
  double differs = 0;
  for (double t = 0; t < 120; t += 0.0137) {
    EXPECT_EQ(a->AnglesAt(t), b->AnglesAt(t));
    differs = std::max(differs, (a->AnglesAt(t) - c->AnglesAt(t)).cwiseAbs().maxCoeff());
  }
  EXPECT_GT(differs, 0.1);
}

TEST_F(MotionTest, ReferenceSessionCoversEveryRangeWithinLimitsSmoothlyAndCoupled) {
  MotionOptions options;  // the 600 s reference session
  auto motion = GenerateTrackingMotion(*composed_, options, 7);
  ASSERT_TRUE(motion.ok()) << motion.status();
  const int n = composed_->num_sensors();
  ASSERT_EQ(motion->num_joints(), n);
  EXPECT_EQ(motion->duration_s(), 600);
  std::vector<std::pair<int, int>> coupled = CoupledJointPairs(composed_->spec);
  ASSERT_EQ(coupled.size(), 4u);

  Eigen::VectorXd lo(n), hi(n), seen_lo = Eigen::VectorXd::Constant(n, 1e9),
                                seen_hi = Eigen::VectorXd::Constant(n, -1e9);
  Eigen::VectorXd at_limit_s = Eigen::VectorXd::Zero(n);
  for (int i = 0; i < n; ++i) {
    JointRange r = composed_->model.GetJointRange(composed_->sensor_joint_ids[i]);
    lo[i] = r.lower;
    hi[i] = r.upper;
  }
  const double dt = 1e-3;  // the sensor stream's rate
  double max_speed = 0, max_fd_error = 0, fast_s = 0;
  Eigen::VectorXd q, v, previous = motion->AnglesAt(0);
  for (double t = dt; t <= 600; t += dt) {
    motion->AnglesAt(t, &q);
    motion->VelocitiesAt(t, &v);
    for (int i = 0; i < n; ++i) {
      ASSERT_GE(q[i], lo[i]) << motion->joint_names()[i] << " t=" << t;
      ASSERT_LE(q[i], hi[i]) << motion->joint_names()[i] << " t=" << t;
      seen_lo[i] = std::min(seen_lo[i], q[i]);
      seen_hi[i] = std::max(seen_hi[i], q[i]);
      if (q[i] == lo[i] || q[i] == hi[i]) at_limit_s[i] += dt;
    }
    for (const auto& [j1, j2] : coupled) ASSERT_LE(q[j1], q[j2]) << "t=" << t;
    max_speed = std::max(max_speed, v.cwiseAbs().maxCoeff());
    fast_s += dt * (v.cwiseAbs().array() > 0.5 * options.max_speed_rad_s).count() / n;
    // The velocities are the angles' derivative (central difference).
    Eigen::VectorXd fd = (motion->AnglesAt(t + 1e-5) - motion->AnglesAt(t - 1e-5)) / 2e-5;
    max_fd_error = std::max(max_fd_error, (fd - v).cwiseAbs().maxCoeff());
    // Smooth: no step between consecutive 1 kHz samples beyond the speed bound.
    ASSERT_LE((q - previous).cwiseAbs().maxCoeff(), options.max_speed_rad_s * dt * 1.0001);
    previous = q;
  }
  for (int i = 0; i < n; ++i) {
    const std::string& name = motion->joint_names()[i];
    EXPECT_LT(seen_lo[i] - lo[i], 1 * kDeg) << name;
    EXPECT_LT(hi[i] - seen_hi[i], 1 * kDeg) << name;
    // Dwell: resting at a stop for a good part of the session.
    EXPECT_GT(at_limit_s[i], 0.5 * options.dwell_fraction * 600) << name;
  }
  std::printf(
      "mean time at a stop %.1f%%, above half the speed bound %.1f%%, peak speed %.2f rad/s\n",
      100 * at_limit_s.mean() / 600, 100 * fast_s / 600, max_speed);
  EXPECT_LE(max_speed, options.max_speed_rad_s);
  EXPECT_GT(max_speed, 0.5 * options.max_speed_rad_s);  // there are fast segments
  EXPECT_LT(max_fd_error, 1e-3);
}

TEST_F(MotionTest, ValidateNamesFieldValueAndRule) {
  MotionOptions options;
  EXPECT_TRUE(options.Validate().ok());
  options.dwell_fraction = 1.5;
  EXPECT_EQ(options.Validate().message(),
            "MotionOptions.dwell_fraction = 1.5: must be in [0, 0.8]");
  options = MotionOptions();
  options.slow_speed_rad_s = 9;
  EXPECT_THAT(std::string(options.Validate().message()), ::testing::HasSubstr("slow_speed_rad_s"));
  options = MotionOptions();
  options.duration_s = -1;
  auto motion = GenerateTrackingMotion(*composed_, options, 1);
  EXPECT_EQ(motion.status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(JointTrajectoryTest, SamplesInterpolateMonotonicallyAndKeepCoupling) {
  Eigen::MatrixXd samples(2, 5);
  samples << 0, 1, 1, 0.5, 0,  // J1
      0, 1, 1.2, 0.5, 0.2;     // J2
  JointTrajectory t = JointTrajectory::FromSamples({"J1", "J2"}, samples, 10, {{0, 1}});
  EXPECT_DOUBLE_EQ(t.duration_s(), 0.4);
  for (double s = 0; s <= 0.4; s += 0.001) {
    Eigen::VectorXd q = t.AnglesAt(s);
    EXPECT_GE(q[0], 0);
    EXPECT_LE(q[0], 1);  // no overshoot of the plateau
    EXPECT_LE(q[0], q[1]);
  }
  EXPECT_DOUBLE_EQ(t.AnglesAt(0.2)[1], 1.2);
}

}  // namespace
}  // namespace calib::sim
