// Gross outliers on small hand-made sessions: what is dropped, what is kept
// (the controls), how raw drops are bridged, and the warnings naming them.
// The whole pipeline on injected outliers is in calibrate_test.cc.
#include "calib/pipeline/gross_outliers.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace calib::pipeline {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;

RobotSpec Spec() {
  RobotSpec spec;
  spec.sensors.push_back({.joint = "J", .manual_calibration = {{1000, 0}, {3000, 90}}});
  spec.sensors.push_back({.joint = "K", .manual_calibration = {{0, 0}, {100, 90}}});
  return spec;
}

// Four markers around (0, 0, 1) in each of `frames` frames; raw of joints J
// (a ramp 1000 -> 3000) and K (constant 50) at 1 kHz.
SessionData Session(int frames, int samples) {
  SessionData s;
  s.id = "robots/h/sessions/t";
  s.marker_ids = {"a", "b", "c", "d"};
  for (int f = 0; f < frames; ++f) {
    s.mocap_timestamps_s.push_back(f / 480.0);
    for (int m = 0; m < 4; ++m) {
      s.positions_m.insert(s.positions_m.end(), {0.05f * m, 0.02f * f, 1.0f});
      s.visible.push_back(1);
    }
  }
  s.joints = {"J", "K"};
  for (int i = 0; i < samples; ++i) {
    s.sensor_timestamps_s.push_back(i / 1000.0);
    s.raw.push_back(1000 + 2000.0 * i / (samples - 1));
    s.raw.push_back(50);
  }
  return s;
}

TEST(GrossOutliers, CleanSessionHasNone) {
  const SessionData s = Session(10, 100);
  ASSERT_TRUE(s.Validate().ok());
  const GrossOutliers found = FindGrossOutliers(s, Spec(), {});
  EXPECT_TRUE(found.empty());
  EXPECT_TRUE(found.warnings.empty());
}

// A marker at 1e30 m in two frames is dropped there, and only there; a
// marker 0.6 m off (a big hand, or a ghost the tracking loss handles) stays.
TEST(GrossOutliers, DropsMarkersFarFromTheFrameMedian) {
  SessionData s = Session(10, 100);
  for (int f : {3, 4}) s.positions_m[(f * 4 + 2) * 3 + 0] = 1e30f;
  s.positions_m[(7 * 4 + 1) * 3 + 2] = 1.6f;  // 0.6 m above the others: kept
  s.visible[5 * 4 + 0] = 0;
  ASSERT_TRUE(s.Validate().ok());
  const GrossOutliers found = FindGrossOutliers(s, Spec(), {});
  EXPECT_THAT(found.marker_drops, ElementsAre(3 * 4 + 2, 4 * 4 + 2));
  EXPECT_TRUE(found.raw_drops.empty());
  ASSERT_EQ(found.warnings.size(), 1u);
  EXPECT_EQ(found.warnings[0],
            "gross_outlier: session robots/h/sessions/t: marker \"c\": 2 of its 10 visible "
            "positions lay more than 1 m from their frame's median marker and were dropped");
  found.Apply(&s);
  EXPECT_EQ(s.visible[3 * 4 + 2], 0);
  EXPECT_EQ(s.positions_m[(3 * 4 + 2) * 3], 0);
  EXPECT_EQ(s.visible[2 * 4 + 2], 1);
  EXPECT_EQ(s.visible[7 * 4 + 1], 1);
  EXPECT_TRUE(s.Validate().ok());

  // A tighter bound catches the 0.6 m one too.
  GrossOutlierOptions tight;
  tight.max_marker_distance_m = 0.5;
  EXPECT_THAT(FindGrossOutliers(Session(10, 100), Spec(), tight).marker_drops, ElementsAre());
  SessionData off = Session(10, 100);
  off.positions_m[(7 * 4 + 1) * 3 + 2] = 1.6f;
  EXPECT_THAT(FindGrossOutliers(off, Spec(), tight).marker_drops, ElementsAre(7 * 4 + 1));
}

// A run of raw values at 3e38 (and one at -1e9) in joint J is dropped and
// bridged linearly from J's neighbours, J's other samples and joint K
// untouched; a value beyond J's table but within the margin stays.
TEST(GrossOutliers, DropsRawOutsideThePlausibleRangeAndBridgesIt) {
  SessionData s = Session(10, 1001);
  const SessionData clean = s;
  for (int i = 400; i < 410; ++i) s.raw[i * 2 + 0] = 3e38;
  s.raw[999 * 2 + 0] = -1e9;  // the last two samples: held from their neighbour
  s.raw[1000 * 2 + 0] = -1e9;
  s.raw[500 * 2 + 0] = 4500;  // past the table (3000) by less than its width
  s.raw[700 * 2 + 0] = 1e12;  // a one-sample spike: the median prefilter's
  ASSERT_TRUE(s.Validate().ok());
  const GrossOutliers found = FindGrossOutliers(s, Spec(), {});
  ASSERT_EQ(found.raw_drops.size(), 12u);
  EXPECT_EQ(found.raw_drops.front(), 400 * 2);
  EXPECT_EQ(found.raw_drops.back(), 1000 * 2);
  ASSERT_EQ(found.warnings.size(), 1u);
  EXPECT_THAT(found.warnings[0], HasSubstr("joint \"J\": 12 of 1001 raw values lay outside"));
  EXPECT_THAT(found.warnings[0], HasSubstr("gross_outlier: session robots/h/sessions/t"));
  found.Apply(&s);
  for (int i = 400; i < 410; ++i) EXPECT_NEAR(s.raw[i * 2], clean.raw[i * 2], 1e-6) << i;
  EXPECT_NEAR(s.raw[1000 * 2], clean.raw[998 * 2], 1e-9);
  EXPECT_NEAR(s.raw[999 * 2], clean.raw[998 * 2], 1e-9);
  EXPECT_EQ(s.raw[500 * 2], 4500);
  EXPECT_EQ(s.raw[700 * 2], 1e12);

  // Without the median prefilter, the spike is dropped too.
  GrossOutlierOptions unfiltered;
  unfiltered.median_window = 1;
  SessionData spiky = clean;
  spiky.raw[700 * 2] = 1e12;
  EXPECT_THAT(FindGrossOutliers(spiky, Spec(), unfiltered).raw_drops, ElementsAre(700 * 2));
  for (int i = 0; i < 1001; ++i) EXPECT_EQ(s.raw[i * 2 + 1], 50) << i;
}

// A joint the robot config does not know still gets its observed range.
TEST(GrossOutliers, UnknownJointUsesItsObservedRange) {
  SessionData s = Session(10, 1001);
  s.joints = {"X", "K"};
  s.raw[10 * 2] = s.raw[11 * 2] = 1e12;
  const GrossOutliers found = FindGrossOutliers(s, Spec(), {});
  EXPECT_THAT(found.raw_drops, ElementsAre(10 * 2, 11 * 2));
  ASSERT_EQ(found.warnings.size(), 1u);
  EXPECT_THAT(found.warnings[0], HasSubstr("joint \"X\": 2 of 1001"));
}

TEST(GrossOutliers, InvalidOptionsNameTheField) {
  GrossOutlierOptions o;
  o.max_marker_distance_m = 0;
  EXPECT_THAT(o.Validate().message(), HasSubstr("max_marker_distance_m = 0"));
  o = {};
  o.raw_quantile = 0.5;
  EXPECT_THAT(o.Validate().message(), HasSubstr("raw_quantile = 0.5"));
  o = {};
  o.median_window = 2;
  EXPECT_THAT(o.Validate().message(), HasSubstr("median_window = 2"));
  o = {};
  o.raw_margin_fraction = -1;
  EXPECT_THAT(o.Validate().message(), HasSubstr("raw_margin_fraction = -1"));
}

}  // namespace
}  // namespace calib::pipeline
