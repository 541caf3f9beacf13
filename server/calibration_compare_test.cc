#include "server/calibration_compare.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace calib::server {
namespace {

using ::testing::HasSubstr;

// A joint whose curve is angle = offset + raw / 20 over [lo, hi], with a
// flat sigma band.
v1::JointResult Joint(const std::string& name, double offset_deg, double sigma_deg,
                      double lo = 1000, double hi = 3000) {
  v1::JointResult j;
  j.set_joint(name);
  j.set_joint_status(v1::JOINT_OK);
  j.set_raw_min(lo);
  j.set_raw_max(hi);
  for (double raw = lo; raw <= hi; raw += 100) {
    v1::CalibrationPoint* p = j.add_curve_points();
    p->set_raw(raw);
    p->set_angle_deg(offset_deg + raw / 20);
    v1::SigmaPoint* s = j.add_sigma_band();
    s->set_raw(raw);
    s->set_sigma_deg(sigma_deg);
  }
  return j;
}

TEST(CompareResultsTest, VerdictsFromTheDifferenceAgainstTheCombinedSigma) {
  v1::CalibrationResult a, b;
  *a.add_joints() = Joint("same", 0, 0.1);
  *b.add_joints() = Joint("same", 0, 0.1);
  *a.add_joints() = Joint("moved", 0, 0.1);
  *b.add_joints() = Joint("moved", 1.0, 0.1);  // 1 deg against sqrt(2) x 0.1
  *a.add_joints() = Joint("within", 0, 0.1);
  *b.add_joints() = Joint("within", 0.2, 0.1);  // 1.41 sigma
  v1::CompareCalibrationsResponse r = CompareResults(a, b, 3.0);
  ASSERT_EQ(r.joints_size(), 3);
  EXPECT_EQ(r.joints(0).verdict(), v1::JointComparison::UNCHANGED);
  EXPECT_DOUBLE_EQ(r.joints(0).max_difference_deg(), 0);
  EXPECT_EQ(r.joints(1).verdict(), v1::JointComparison::CHANGED);
  EXPECT_NEAR(r.joints(1).max_difference_deg(), 1.0, 1e-9);
  EXPECT_NEAR(r.joints(1).combined_sigma_deg(), std::sqrt(2.0) * 0.1, 1e-9);
  EXPECT_NEAR(r.joints(1).max_z(), 1.0 / (std::sqrt(2.0) * 0.1), 1e-6);
  EXPECT_EQ(r.joints(2).verdict(), v1::JointComparison::UNCHANGED);
  EXPECT_NEAR(r.joints(2).max_z(), 0.2 / (std::sqrt(2.0) * 0.1), 1e-6);
  EXPECT_EQ(r.changed(), 1);
  EXPECT_EQ(r.unchanged(), 2);
  // A lower threshold flags the 1.41-sigma joint too.
  EXPECT_EQ(CompareResults(a, b, 1.0).changed(), 2);
}

TEST(CompareResultsTest, OnlyTheSharedRawRangeCounts) {
  v1::CalibrationResult a, b;
  *a.add_joints() = Joint("j", 0, 0.1, 1000, 2000);
  v1::JointResult bent = Joint("j", 0, 0.1, 1500, 3000);
  // Far off above raw 2000, where a has no data: not counted.
  for (v1::CalibrationPoint& p : *bent.mutable_curve_points()) {
    if (p.raw() > 2000) p.set_angle_deg(p.angle_deg() + 30);
  }
  *b.add_joints() = bent;
  v1::CompareCalibrationsResponse r = CompareResults(a, b, 3.0);
  ASSERT_EQ(r.joints_size(), 1);
  EXPECT_EQ(r.joints(0).shared_raw_min(), 1500);
  EXPECT_EQ(r.joints(0).shared_raw_max(), 2000);
  EXPECT_EQ(r.joints(0).verdict(), v1::JointComparison::UNCHANGED);
}

TEST(CompareResultsTest, NotComparableSaysWhy) {
  v1::CalibrationResult a, b;
  *a.add_joints() = Joint("apart", 0, 0.1, 1000, 1500);
  *b.add_joints() = Joint("apart", 0, 0.1, 2000, 3000);
  v1::JointResult unfit = Joint("unfit", 0, 0.1);
  unfit.set_joint_status(v1::JOINT_UNOBSERVED);
  *a.add_joints() = Joint("unfit", 0, 0.1);
  *b.add_joints() = unfit;
  *a.add_joints() = Joint("only-a", 0, 0.1);
  *b.add_joints() = Joint("only-b", 0, 0.1);
  v1::CompareCalibrationsResponse r = CompareResults(a, b, 3.0);
  ASSERT_EQ(r.joints_size(), 4);
  EXPECT_EQ(r.not_comparable(), 4);
  EXPECT_THAT(r.joints(0).reason(), HasSubstr("do not overlap"));
  EXPECT_THAT(r.joints(1).reason(), HasSubstr("b did not fit it (JOINT_UNOBSERVED)"));
  EXPECT_EQ(r.joints(2).reason(), "b has no such joint");
  EXPECT_EQ(r.joints(3).joint(), "only-b");
  EXPECT_EQ(r.joints(3).reason(), "a has no such joint");
}

TEST(CompareResultsTest, ManualTablesCompareWithZeroSigma) {
  v1::RobotConfig config;
  v1::JointSensor* s = config.add_sensors();
  s->set_joint("j");
  for (double raw : {1000.0, 3000.0}) {
    v1::CalibrationPoint* p = s->add_manual_calibration();
    p->set_raw(raw);
    p->set_angle_deg(raw / 20);
  }
  const v1::CalibrationResult manual = ManualTablesAsResult(config);
  ASSERT_EQ(manual.joints_size(), 1);
  EXPECT_EQ(manual.joints(0).raw_min(), 1000);
  v1::CalibrationResult fitted;
  *fitted.add_joints() = Joint("j", 0.5, 0.1);
  v1::CompareCalibrationsResponse r = CompareResults(manual, fitted, 3.0);
  EXPECT_EQ(r.joints(0).verdict(), v1::JointComparison::CHANGED);  // 0.5 deg vs 0.1
  EXPECT_NEAR(r.joints(0).combined_sigma_deg(), 0.1, 1e-9);
  // Two manual tables: no sigma at all, floored.
  r = CompareResults(manual, manual, 3.0);
  EXPECT_EQ(r.joints(0).verdict(), v1::JointComparison::UNCHANGED);
  EXPECT_EQ(r.joints(0).combined_sigma_deg(), kMinCombinedSigmaDeg);
}

}  // namespace
}  // namespace calib::server
