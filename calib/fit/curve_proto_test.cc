#include "calib/fit/curve_proto.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>

namespace calib::fit {
namespace {

using ::testing::HasSubstr;

constexpr double kDeg = M_PI / 180;

v1::JointResult AffineJoint() {
  v1::JointResult j;
  j.set_joint("FFJ3");
  j.set_joint_status(v1::JOINT_OK);
  j.mutable_affine()->set_slope_rad_per_count(0.001);
  j.mutable_affine()->set_offset_rad(-1);
  j.set_correction_offset_rad(0.01);
  j.set_correction_gain(0.98);
  return j;
}

TEST(FittedCurveFromProtoTest, AppliesTheCorrectionToTheAffineCurve) {
  absl::StatusOr<FittedCurve> c = FittedCurveFromProto(AffineJoint(), "joint FFJ3");
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_NEAR(c->AngleDegFromRaw(2000), (0.01 + 0.98 * (2.0 - 1)) / kDeg, 1e-9);
  EXPECT_NEAR(c->AngleDegFromRaw(1000), 0.01 / kDeg, 1e-9);
}

TEST(FittedCurveFromProtoTest, RationalCurveMatchesTheEngineModelInsideAndBeyondItsRange) {
  v1::JointResult j;
  j.set_joint("WRJ1");
  j.set_joint_status(v1::JOINT_OK);
  v1::RationalCurve* r = j.mutable_rational();
  r->set_mu(2000);
  r->set_sigma(300);
  for (double p : {0.01, -0.02, 0.4, 0.1}) r->add_p(p);
  for (double q : {0.1, 2.0}) r->add_q(q);
  r->set_raw_min(1500);
  r->set_raw_max(2600);
  j.set_correction_gain(1);
  absl::StatusOr<FittedCurve> c = FittedCurveFromProto(j, "joint " + j.joint());
  ASSERT_TRUE(c.ok()) << c.status();
  const fit::RationalHallModel m{2000, 300, {0.01, -0.02, 0.4, 0.1}, {0.1, 2.0}, 1500, 2600};
  for (double raw : {1000.0, 1500.0, 2100.0, 2600.0, 3500.0}) {
    EXPECT_NEAR(c->AngleDegFromRaw(raw), m.AngleRadFromRaw(raw) / kDeg, 1e-9) << raw;
  }
  // Beyond the range the curve continues linearly.
  const double a = c->AngleDegFromRaw(2700), b = c->AngleDegFromRaw(2800),
               d = c->AngleDegFromRaw(2900);
  EXPECT_NEAR(b - a, d - b, 1e-9);
}

TEST(FittedCurveFromProtoTest, RejectsWhatIsNotANewCurve) {
  v1::JointResult kept = AffineJoint();
  kept.set_joint_status(v1::JOINT_UNOBSERVED);
  EXPECT_THAT(FittedCurveFromProto(kept, "joint " + kept.joint()).status().message(),
              HasSubstr("FFJ3"));
  v1::JointResult no_curve = AffineJoint();
  no_curve.clear_affine();
  EXPECT_THAT(FittedCurveFromProto(no_curve, "joint " + no_curve.joint()).status().message(),
              HasSubstr("no curve"));
  v1::JointResult no_gain = AffineJoint();
  no_gain.set_correction_gain(0);
  EXPECT_THAT(FittedCurveFromProto(no_gain, "joint " + no_gain.joint()).status().message(),
              HasSubstr("correction_gain"));
  v1::JointResult short_p = AffineJoint();
  short_p.mutable_rational()->add_p(1);
  EXPECT_THAT(FittedCurveFromProto(short_p, "joint " + short_p.joint()).status().message(),
              HasSubstr("coefficients"));
}

}  // namespace
}  // namespace calib::fit
