#include "calib/fit/manual_calibration.h"

#include <gtest/gtest.h>

#include <vector>

namespace calib::fit {
namespace {

// FFJ1's row of docs/formats.md §2 (decreasing raw with angle).
const std::vector<CalibrationPoint> kFfj1 = {
    {3001, 0}, {2319, 22.5}, {1484, 45}, {689, 67.5}, {195, 90}};

TEST(PiecewiseLinearCalibration, InterpolatesAtAndBetweenPoints) {
  auto cal = PiecewiseLinearCalibration::Create(kFfj1);
  ASSERT_TRUE(cal.ok()) << cal.status();
  for (const CalibrationPoint& p : kFfj1)
    EXPECT_DOUBLE_EQ(cal->AngleDegFromRaw(p.raw), p.angle_deg);
  EXPECT_NEAR(cal->AngleDegFromRaw((2319 + 1484) / 2.0), 33.75, 1e-12);
  EXPECT_NEAR(cal->AngleRadFromRaw(1484), 45 * M_PI / 180, 1e-12);
  EXPECT_EQ(cal->points().front().raw, 195);  // sorted by raw
  EXPECT_FALSE(cal->increasing());
}

TEST(PiecewiseLinearCalibration, ExtrapolatesAlongEndSegments) {
  auto cal = PiecewiseLinearCalibration::Create(kFfj1);
  ASSERT_TRUE(cal.ok());
  // Beyond raw 3001: the 2319..3001 segment continues (22.5 deg per 682 counts).
  EXPECT_NEAR(cal->AngleDegFromRaw(3001 + 682), -22.5, 1e-9);
  // Below raw 195: the 195..689 segment continues.
  EXPECT_NEAR(cal->AngleDegFromRaw(195 - 494), 112.5, 1e-9);
}

TEST(PiecewiseLinearCalibration, InverseRoundTripsIncludingExtrapolation) {
  for (const auto& table :
       {kFfj1, std::vector<CalibrationPoint>{
                   {784, -20}, {1254, -10}, {1680, 0}, {1906, 10}, {2013, 20}}}) {
    auto cal = PiecewiseLinearCalibration::Create(table);
    ASSERT_TRUE(cal.ok());
    for (double raw = -500; raw <= 4500; raw += 37.5) {
      EXPECT_NEAR(cal->RawFromAngleDeg(cal->AngleDegFromRaw(raw)), raw, 1e-8);
    }
  }
}

TEST(PiecewiseLinearCalibration, UnsortedInputIsSorted) {
  auto cal = PiecewiseLinearCalibration::Create({{1418, 10}, {3083, -30}, {1713, 0}});
  ASSERT_TRUE(cal.ok()) << cal.status();
  EXPECT_NEAR(cal->AngleDegFromRaw(1565.5), 5, 1e-12);
}

TEST(PiecewiseLinearCalibration, ValidateRejectsBadTables) {
  EXPECT_EQ(PiecewiseLinearCalibration::Validate({{1, 0}}).code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(PiecewiseLinearCalibration::Validate({{100, 0}, {100, 10}}).code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(PiecewiseLinearCalibration::Validate({{100, 0}, {NAN, 10}}).code(),
            absl::StatusCode::kInvalidArgument);
  // The real-world defect of docs/formats.md §2.
  absl::Status s = PiecewiseLinearCalibration::Validate({{1162, 0}, {2612, 22.5}, {2164, 45}});
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("monotonic"), std::string::npos) << s;
  EXPECT_FALSE(PiecewiseLinearCalibration::Create({{1162, 0}, {2612, 22.5}, {2164, 45}}).ok());
  EXPECT_TRUE(PiecewiseLinearCalibration::Validate(kFfj1).ok());
}

}  // namespace
}  // namespace calib::fit
