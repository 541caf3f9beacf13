#include "client/report/joint_accuracy.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>

#include "client/report/joint_series.h"

namespace calib::report {
namespace {

using ::testing::HasSubstr;

constexpr double kDegPerCount = 0.0009 * 180 / M_PI;

// The new curve: angle = (raw - 2000) * 0.0009 rad over raw 1400..2600, its
// band `sigma_deg` at 21 points.
calib::v1::JointResult Fitted(double sigma_deg) {
  calib::v1::JointResult j;
  j.set_joint("FFJ3");
  j.set_joint_status(v1::JOINT_OK);
  j.mutable_affine()->set_slope_rad_per_count(0.0009);
  j.mutable_affine()->set_offset_rad(-1.8);
  j.set_correction_gain(1);
  j.set_raw_min(1400);
  j.set_raw_max(2600);
  for (int i = 0; i <= 20; ++i) {
    calib::v1::SigmaPoint* p = j.add_sigma_band();
    p->set_raw(1400 + 60 * i);
    p->set_sigma_deg(sigma_deg);
  }
  j.set_sigma_rms_deg(sigma_deg);
  return j;
}

// A manual table equal to the new curve plus `shift_deg`, over raw lo..hi.
fit::PiecewiseLinearCalibration Manual(double shift_deg, double lo = 1000, double hi = 3000) {
  calib::v1::JointSensor s;
  s.set_joint("FFJ3");
  for (double raw : {lo, hi}) {
    calib::v1::CalibrationPoint* p = s.add_manual_calibration();
    p->set_raw(raw);
    p->set_angle_deg((raw - 2000) * kDegPerCount + shift_deg);
  }
  absl::StatusOr<fit::PiecewiseLinearCalibration> m = ManualTable(s);
  EXPECT_TRUE(m.ok()) << m.status();
  return *m;
}

fit::FittedCurve Fresh(const calib::v1::JointResult& j) {
  absl::StatusOr<fit::FittedCurve> f = fit::FittedCurveFromProto(j, "FFJ3");
  EXPECT_TRUE(f.ok()) << f.status();
  return *f;
}

TEST(AssessJointTest, VerdictFollowsTheDifferenceInSigmas) {
  const calib::v1::JointResult j = Fitted(0.05);
  const fit::FittedCurve fresh = Fresh(j);
  struct Case {
    double shift_deg;
    Verdict verdict;
    const char* text;
  };
  for (const Case& c : {Case{0.5, Verdict::kNewRecommended,
                             "manual differs by 10.0σ RMS (up to 10.0σ): new calibration "
                             "recommended"},
                        Case{-0.16, Verdict::kNewRecommended, "differs by 3.2σ"},
                        Case{0.125, Verdict::kMarginal, "differs by 2.5σ RMS"},
                        Case{0.06, Verdict::kNoMeasurableDifference,
                             "manual within 1.2σ RMS (up to 1.2σ): no measurable difference"},
                        Case{0, Verdict::kNoMeasurableDifference, "within 0.0σ"}}) {
    const fit::PiecewiseLinearCalibration manual = Manual(c.shift_deg);
    const JointAccuracy a = AssessJoint(j, &manual, &fresh);
    EXPECT_EQ(a.verdict, c.verdict) << c.shift_deg << ": " << a.text;
    EXPECT_THAT(a.text, HasSubstr(c.text)) << c.shift_deg;
    EXPECT_EQ(a.points, 21);
    EXPECT_NEAR(a.z_rms, std::abs(c.shift_deg) / 0.05, 1e-6);
  }
}

TEST(AssessJointTest, RmsAndMaxOverTheSharedRange) {
  const calib::v1::JointResult j = Fitted(0.1);
  const fit::FittedCurve fresh = Fresh(j);
  // The manual table: right at raw 2000, 0.6 deg off at both ends of the
  // covered range, and stopping at 2300 (points 1400..2300: 16 of them).
  calib::v1::JointSensor s;
  s.set_joint("FFJ3");
  for (auto [raw, shift] : {std::pair{1400.0, 0.6}, {2000.0, 0.0}, {2300.0, 0.3}}) {
    calib::v1::CalibrationPoint* p = s.add_manual_calibration();
    p->set_raw(raw);
    p->set_angle_deg((raw - 2000) * kDegPerCount + shift);
  }
  const fit::PiecewiseLinearCalibration manual = *ManualTable(s);
  const JointAccuracy a = AssessJoint(j, &manual, &fresh);
  EXPECT_EQ(a.shared_raw_min, 1400);
  EXPECT_EQ(a.shared_raw_max, 2300);
  EXPECT_EQ(a.points, 16);
  EXPECT_NEAR(a.z_max, 6, 1e-6);
  // z = 6 - 0.6 i for i = 0..10 (1400..2000), then 0.6 i' for 2060..2300.
  double sum = 0;
  for (int i = 0; i <= 10; ++i) sum += (6.0 - 0.6 * i) * (6.0 - 0.6 * i);
  for (int i = 1; i <= 5; ++i) sum += (0.6 * i) * (0.6 * i);
  EXPECT_NEAR(a.z_rms, std::sqrt(sum / 16), 1e-6);
}

TEST(AssessJointTest, WideBandsAndMissingComparisonsSaySo) {
  const calib::v1::JointResult wide = Fitted(1.5);
  const fit::FittedCurve fresh = Fresh(wide);
  const fit::PiecewiseLinearCalibration close = Manual(0.5);
  JointAccuracy a = AssessJoint(wide, &close, &fresh);
  EXPECT_EQ(a.verdict, Verdict::kBandTooWide);
  EXPECT_EQ(a.text, "band wider than 1.0 deg (1.50 deg RMS): recalibrate with more range");
  // A difference far outside even a wide band is still reported as such.
  const fit::PiecewiseLinearCalibration far = Manual(6);
  EXPECT_EQ(AssessJoint(wide, &far, &fresh).verdict, Verdict::kNewRecommended);
  // No manual table, or one that covers too little of the range.
  const calib::v1::JointResult j = Fitted(0.05);
  a = AssessJoint(j, nullptr, &fresh);
  EXPECT_EQ(a.verdict, Verdict::kNoManual);
  EXPECT_TRUE(std::isnan(a.z_rms));
  const fit::PiecewiseLinearCalibration short_table = Manual(0.5, 2500, 3000);
  a = AssessJoint(j, &short_table, &fresh);
  EXPECT_EQ(a.verdict, Verdict::kNoSharedRange);
  EXPECT_EQ(a.text, "the manual table covers 8% of the data's raw range: no comparison");
  // No band; not fitted.
  calib::v1::JointResult no_band = j;
  no_band.clear_sigma_band();
  EXPECT_EQ(AssessJoint(no_band, &close, &fresh).verdict, Verdict::kNoBand);
  calib::v1::JointResult kept = j;
  kept.set_joint_status(v1::JOINT_UNOBSERVED);
  EXPECT_EQ(AssessJoint(kept, &close, nullptr).verdict, Verdict::kNotFitted);
  EXPECT_STREQ(VerdictName(Verdict::kNewRecommended), "new_recommended");
}

TEST(SigmaAtRawTest, InterpolatesInsideTheBandOnly) {
  calib::v1::JointResult j = Fitted(0.1);
  j.mutable_sigma_band(1)->set_sigma_deg(0.4);  // raw 1460
  EXPECT_NEAR(SigmaAtRaw(j, 1400), 0.1, 1e-12);
  EXPECT_NEAR(SigmaAtRaw(j, 1430), 0.25, 1e-12);
  EXPECT_NEAR(SigmaAtRaw(j, 1460), 0.4, 1e-12);
  EXPECT_NEAR(SigmaAtRaw(j, 2600), 0.1, 1e-12);
  EXPECT_TRUE(std::isnan(SigmaAtRaw(j, 1399)));
  EXPECT_TRUE(std::isnan(SigmaAtRaw(j, 2601)));
  j.clear_sigma_band();
  EXPECT_TRUE(std::isnan(SigmaAtRaw(j, 2000)));
}

}  // namespace
}  // namespace calib::report
