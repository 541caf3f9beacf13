#include "client/report/joint_series.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

namespace calib::report {
namespace {

using ::testing::HasSubstr;

calib::v1::JointSensor Sensor(const std::string& joint,
                              std::vector<std::pair<double, double>> table) {
  calib::v1::JointSensor s;
  s.set_joint(joint);
  for (const auto& [raw, deg] : table) {
    calib::v1::CalibrationPoint* p = s.add_manual_calibration();
    p->set_raw(raw);
    p->set_angle_deg(deg);
  }
  return s;
}

TEST(ManualTableTest, EvaluatesByShadowsRuleAndNamesTheJointOfABadTable) {
  // Unsorted rows: sorted by raw, extrapolated along the end segments.
  absl::StatusOr<fit::PiecewiseLinearCalibration> t =
      ManualTable(Sensor("FFJ3", {{3000, 90}, {1000, 0}, {2000, 30}}));
  ASSERT_TRUE(t.ok()) << t.status();
  EXPECT_DOUBLE_EQ(t->AngleDegFromRaw(1500), 15);
  EXPECT_DOUBLE_EQ(t->AngleDegFromRaw(500), -15);
  EXPECT_DOUBLE_EQ(t->AngleDegFromRaw(3500), 120);
  // The real-world defect of docs/formats.md §2: not monotonic.
  absl::StatusOr<fit::PiecewiseLinearCalibration> bad =
      ManualTable(Sensor("THJ2", {{1162, 0}, {2612, 22.5}, {2164, 45}}));
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(bad.status().message(), HasSubstr("THJ2"));
}

// A joint moving as 20 deg * sin(2 pi 0.5 t) on the mocap clock, seen by the
// markers at 100 Hz and by a sensor on a clock 50 ms ahead at 1 kHz whose
// manual table is the exact inverse of its raw mapping.
struct Synthetic {
  calib::v1::SessionAngles angles;
  formats::SensorTable sensors;
  std::map<std::string, JointCalibrations> calibrations;
  static constexpr double kOffsetS = 0.05;
  static constexpr double kT0 = 100;  // mocap clock at the first frame
  static double Angle(double t_mocap) { return 20 * std::sin(M_PI * (t_mocap - kT0)); }
};

Synthetic MakeSynthetic(double duration_s, double frame_hz) {
  Synthetic s;
  s.angles.set_session("robots/hand/sessions/tracking");
  s.angles.add_joints("FFJ3");
  for (int f = 0; f < duration_s * frame_hz; ++f) {
    const double t = Synthetic::kT0 + f / frame_hz;
    s.angles.add_timestamps_s(t);
    s.angles.add_angles_deg(static_cast<float>(Synthetic::Angle(t)));
  }
  s.sensors.joints = {"FFJ3"};
  for (int i = 0; i < duration_s * 1000; ++i) {
    const double sensor_t = Synthetic::kT0 + Synthetic::kOffsetS + i * 1e-3;
    s.sensors.timestamps_s.push_back(sensor_t);
    // raw = 2000 + 10 * angle (deg), read at the sensor sample's mocap time.
    s.sensors.raw.push_back(
        static_cast<float>(2000 + 10 * Synthetic::Angle(sensor_t - Synthetic::kOffsetS)));
  }
  JointCalibrations c;
  c.manual = *ManualTable(Sensor("FFJ3", {{1000, -100}, {3000, 100}}));
  s.calibrations["FFJ3"] = std::move(c);
  return s;
}

TEST(JointTimeSeriesTest, PlacesSensorSamplesOnTheMocapClockByTheOffset) {
  Synthetic s = MakeSynthetic(10, 100);
  TimeSeriesOptions options;
  options.clock_offset_s = Synthetic::kOffsetS;
  options.buckets = 2000;  // no thinning of the 10000 samples' shape
  absl::StatusOr<SessionTimeSeries> series =
      JointTimeSeriesFor(s.angles, s.sensors, s.calibrations, options);
  ASSERT_TRUE(series.ok()) << series.status();
  EXPECT_DOUBLE_EQ(series->t0_s, Synthetic::kT0);
  const JointTimeSeries& j = series->joints.at("FFJ3");
  ASSERT_FALSE(j.manual.x.empty());
  EXPECT_TRUE(j.fresh.x.empty());  // no new calibration given
  double worst = 0;
  for (size_t i = 0; i < j.manual.x.size(); ++i) {
    worst = std::max(worst, std::abs(j.manual.y[i] - Synthetic::Angle(j.manual.x[i] + 100)));
  }
  // float raw counts: ~1e-4 counts -> 1e-5 deg; the wrong sign would be
  // 0.1 s * 63 deg/s off.
  EXPECT_LT(worst, 0.01);
  ASSERT_EQ(j.estimate.x.size(), 1000u);
  EXPECT_NEAR(j.estimate.y[250], Synthetic::Angle(102.5), 1e-4);

  // The same data read with the opposite sign is visibly off.
  options.clock_offset_s = -Synthetic::kOffsetS;
  series = JointTimeSeriesFor(s.angles, s.sensors, s.calibrations, options);
  ASSERT_TRUE(series.ok());
  const JointTimeSeries& wrong = series->joints.at("FFJ3");
  worst = 0;
  for (size_t i = 0; i < wrong.manual.x.size(); ++i) {
    worst =
        std::max(worst, std::abs(wrong.manual.y[i] - Synthetic::Angle(wrong.manual.x[i] + 100)));
  }
  EXPECT_GT(worst, 5);
}

TEST(JointTimeSeriesTest, ThinsLongSessionsAndBreaksLinesAtRecordingGaps) {
  // 10 minutes at 480 Hz and 1 kHz.
  Synthetic s = MakeSynthetic(600, 480);
  // A 2 s hole in the marker frames.
  calib::v1::SessionAngles holed;
  holed.set_session(s.angles.session());
  holed.add_joints("FFJ3");
  for (int f = 0; f < s.angles.timestamps_s_size(); ++f) {
    const double t = s.angles.timestamps_s(f);
    if (t > 400 && t < 402) continue;
    holed.add_timestamps_s(t);
    holed.add_angles_deg(s.angles.angles_deg(f));
  }
  TimeSeriesOptions options;
  options.clock_offset_s = Synthetic::kOffsetS;
  options.buckets = 500;
  absl::StatusOr<SessionTimeSeries> series =
      JointTimeSeriesFor(holed, s.sensors, s.calibrations, options);
  ASSERT_TRUE(series.ok()) << series.status();
  EXPECT_NEAR(series->span_s, 600, 0.01);
  const JointTimeSeries& j = series->joints.at("FFJ3");
  EXPECT_LE(j.estimate.x.size(), 1500u);
  EXPECT_LE(j.manual.x.size(), 1500u);
  int gaps = 0;
  for (size_t i = 0; i < j.estimate.y.size(); ++i) {
    if (std::isnan(j.estimate.y[i])) {
      ++gaps;
      EXPECT_NEAR(j.estimate.x[i], 300, 2);  // at the hole (t0 = 100)
    }
  }
  EXPECT_GE(gaps, 1);
  for (double v : j.manual.y) EXPECT_FALSE(std::isnan(v));
}

TEST(JointTimeSeriesTest, RejectsInconsistentSizesAndSkipsUnknownJoints) {
  Synthetic s = MakeSynthetic(1, 100);
  s.angles.add_angles_deg(1);  // one value too many
  TimeSeriesOptions options;
  EXPECT_EQ(JointTimeSeriesFor(s.angles, s.sensors, s.calibrations, options).status().code(),
            absl::StatusCode::kInvalidArgument);
  s = MakeSynthetic(1, 100);
  s.sensors.raw.pop_back();
  EXPECT_EQ(JointTimeSeriesFor(s.angles, s.sensors, s.calibrations, options).status().code(),
            absl::StatusCode::kInvalidArgument);
  s = MakeSynthetic(1, 100);
  s.calibrations["MFJ3"] = {};  // neither in the angles nor in the samples
  absl::StatusOr<SessionTimeSeries> series =
      JointTimeSeriesFor(s.angles, s.sensors, s.calibrations, options);
  ASSERT_TRUE(series.ok());
  EXPECT_TRUE(series->joints.at("MFJ3").estimate.x.empty());
  EXPECT_TRUE(series->joints.at("MFJ3").manual.x.empty());
}

}  // namespace
}  // namespace calib::report
