#include "calib/align/clock_offset.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <utility>
#include <vector>

#include "calib/robot_spec.h"
#include "calib/sim/simulator.h"
#include "calib/testing/builtin_hand.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace calib::align {
namespace {

using ::testing::HasSubstr;

constexpr double kDegToRad = M_PI / 180.0;

// The manual calibration table read as the engine will (calib/fit owns the
// real one): points sorted by raw, linear in between, end segments extended.
double ManualAngleRad(std::vector<CalibrationPoint> table, double raw) {
  std::sort(table.begin(), table.end(),
            [](const CalibrationPoint& a, const CalibrationPoint& b) { return a.raw < b.raw; });
  size_t i = 1;
  while (i + 1 < table.size() && raw > table[i].raw) ++i;
  const CalibrationPoint& a = table[i - 1];
  const CalibrationPoint& b = table[i];
  return (a.angle_deg + (raw - a.raw) / (b.raw - a.raw) * (b.angle_deg - a.angle_deg)) * kDegToRad;
}

struct Inputs {
  sim::Simulation sim;
  Eigen::MatrixXd marker_angles_rad;      // joints x frames, NaN = occluded
  std::vector<double> sensor_angles_rad;  // [sample][joint]
};

// A short tracking session with the given clock offset; marker angles are the
// truth plus 0.2 deg noise with ~8% of frames occluded in runs of 50 frames;
// sensor angles come from the manual (jig) calibration of the raw counts.
Inputs MakeInputs(double sensor_offset_s, uint64_t seed) {
  sim::SimulatorOptions options;
  options.seed = seed;
  options.motion.duration_s = 40;
  options.loop_pairs.clear();
  options.clocks.sensor_offset_s = sensor_offset_s;
  absl::StatusOr<sim::Simulation> s = sim::Simulate(calib::testing::BuiltinHand(), options);
  EXPECT_TRUE(s.ok()) << s.status();
  Inputs in{*std::move(s), {}, {}};
  const sim::SimulatedSession& session = in.sim.sessions.front();
  std::mt19937_64 rng(seed * 7919 + 1);
  std::normal_distribution<double> noise(0, 0.2 * kDegToRad);
  in.marker_angles_rad = session.true_angles_rad;
  for (Eigen::Index f = 0; f < in.marker_angles_rad.size(); ++f)
    in.marker_angles_rad.data()[f] += noise(rng);
  const Eigen::Index frames = in.marker_angles_rad.cols();
  std::uniform_int_distribution<Eigen::Index> start(0, frames - 51);
  for (Eigen::Index j = 0; j < in.marker_angles_rad.rows(); ++j) {
    for (int run = 0; run < frames / 50 / 12; ++run) {
      const Eigen::Index f0 = start(rng);
      in.marker_angles_rad.row(j).segment(f0, 50).setConstant(NAN);
    }
  }
  const size_t joints = session.joints.size();
  in.sensor_angles_rad.resize(session.raw.size());
  for (size_t k = 0; k < session.raw.size(); ++k) {
    in.sensor_angles_rad[k] =
        ManualAngleRad(in.sim.robot.sensors[k % joints].manual_calibration, session.raw[k]);
  }
  return in;
}

// (true offset, seed): each case its own motion and noise realisation.
class ClockOffsetRecoveryTest : public ::testing::TestWithParam<std::pair<double, uint64_t>> {};

TEST_P(ClockOffsetRecoveryTest, RecoversTheSimulatedOffsetWithinOneMillisecond) {
  const Inputs in = MakeInputs(GetParam().first, GetParam().second);
  const sim::SimulatedSession& session = in.sim.sessions.front();
  absl::StatusOr<ClockOffsetEstimate> e =
      EstimateClockOffset(session.mocap_timestamps_s, in.marker_angles_rad,
                          session.sensor_timestamps_s, in.sensor_angles_rad);
  ASSERT_TRUE(e.ok()) << e.status();
  const double truth_s = in.sim.truth.sensor_clock_offset_s;
  const double error_s = e->offset_s - truth_s;
  std::printf(
      "clock offset: true %+.3f ms, estimated %+.4f ms, error %+.4f ms; residual fraction %.3g "
      "(rms %.3f deg), second best %.3g (ratio %.3g), curvature %.3g /s^2, %zu joints, %lld "
      "frames, %d evaluations\n",
      truth_s * 1e3, e->offset_s * 1e3, error_s * 1e3, e->residual_fraction,
      e->residual_rms_rad / kDegToRad, e->second_residual_fraction, e->sharpness_ratio,
      e->curvature_per_s2, e->joints_used.size(), static_cast<long long>(e->frames_used),
      e->evaluations);
  EXPECT_LT(std::abs(error_s), 1e-3);
  EXPECT_GT(e->sharpness_ratio, 3.0);
  EXPECT_GT(e->joints_used.size(), 5u);
}

INSTANTIATE_TEST_SUITE_P(Offsets, ClockOffsetRecoveryTest,
                         ::testing::Values(std::pair<double, uint64_t>{0.008, 11},
                                           std::pair<double, uint64_t>{-0.020, 12},
                                           std::pair<double, uint64_t>{0.035, 13}));

// Sensor angles stored as float (the pipeline's form) give the double
// stream's estimate to well below a microsecond.
TEST(ClockOffsetTest, FloatStreamGivesTheDoubleStreamsEstimate) {
  const Inputs in = MakeInputs(0.008, /*seed=*/11);
  const sim::SimulatedSession& session = in.sim.sessions.front();
  const std::vector<float> as_float(in.sensor_angles_rad.begin(), in.sensor_angles_rad.end());
  absl::StatusOr<ClockOffsetEstimate> d =
      EstimateClockOffset(session.mocap_timestamps_s, in.marker_angles_rad,
                          session.sensor_timestamps_s, in.sensor_angles_rad);
  absl::StatusOr<ClockOffsetEstimate> f = EstimateClockOffset(
      session.mocap_timestamps_s, in.marker_angles_rad, session.sensor_timestamps_s,
      absl::Span<const float>(as_float));
  ASSERT_TRUE(d.ok() && f.ok());
  EXPECT_NEAR(f->offset_s, d->offset_s, 1e-7);
  EXPECT_EQ(f->joints_used, d->joints_used);
}

// A calibration with another offset and gain gives the same estimate: the
// per-joint polynomial absorbs any affine change of the sensor angles.
TEST(ClockOffsetTest, InsensitiveToCalibrationOffsetAndGain) {
  Inputs in = MakeInputs(0.008, /*seed=*/21);
  const sim::SimulatedSession& session = in.sim.sessions.front();
  absl::StatusOr<ClockOffsetEstimate> a =
      EstimateClockOffset(session.mocap_timestamps_s, in.marker_angles_rad,
                          session.sensor_timestamps_s, in.sensor_angles_rad);
  for (double& x : in.sensor_angles_rad) x = 1.07 * x + 0.05;
  absl::StatusOr<ClockOffsetEstimate> b =
      EstimateClockOffset(session.mocap_timestamps_s, in.marker_angles_rad,
                          session.sensor_timestamps_s, in.sensor_angles_rad);
  ASSERT_TRUE(a.ok()) << a.status();
  ASSERT_TRUE(b.ok()) << b.status();
  std::printf(
      "clock offset (seed 21): error %+.4f ms; after a 7%% gain and 0.05 rad offset: %+.4f ms\n",
      (a->offset_s - in.sim.truth.sensor_clock_offset_s) * 1e3,
      (b->offset_s - in.sim.truth.sensor_clock_offset_s) * 1e3);
  EXPECT_NEAR(a->offset_s, b->offset_s, 1e-5);
  EXPECT_LT(std::abs(a->offset_s - in.sim.truth.sensor_clock_offset_s), 1e-3);
}

// All joints static (constant angles plus noise on both sides): a clear error.
TEST(ClockOffsetTest, StaticMotionIsAClearError) {
  const int joints = 4;
  std::vector<double> mocap_t, sensor_t, sensor;
  for (int f = 0; f < 480 * 10; ++f) mocap_t.push_back(f / 480.0);
  std::mt19937_64 rng(5);
  std::normal_distribution<double> noise(0, 0.2 * kDegToRad);
  Eigen::MatrixXd marker(joints, static_cast<Eigen::Index>(mocap_t.size()));
  for (Eigen::Index f = 0; f < marker.cols(); ++f)
    for (int j = 0; j < joints; ++j) marker(j, f) = 0.1 * j + noise(rng);
  for (int i = 0; i < 1000 * 10; ++i) {
    sensor_t.push_back(0.008 + i * 1e-3);
    for (int j = 0; j < joints; ++j) {
      // Joint 2 moves, by +-0.5 deg: the largest spread, still too small.
      const double wiggle = j == 2 ? 0.5 * kDegToRad * std::sin(i * 1e-3) : 0.0;
      sensor.push_back(0.1 * j + 0.02 + wiggle + noise(rng));
    }
  }
  absl::StatusOr<ClockOffsetEstimate> e = EstimateClockOffset(mocap_t, marker, sensor_t, sensor);
  ASSERT_FALSE(e.ok());
  EXPECT_EQ(e.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(e.status().message(), HasSubstr("motion too small"));
  EXPECT_THAT(e.status().message(), HasSubstr("of at least 2 deg (largest: "));
  EXPECT_THAT(e.status().message(), HasSubstr(" deg, joint 2)"));
  // With the rows' names, the message names the joint as a user knows it,
  // and no option field.
  ClockOffsetOptions named;
  named.joint_names = {"FFJ1", "FFJ2", "FFJ3", "FFJ4"};
  e = EstimateClockOffset(mocap_t, marker, sensor_t, sensor, named);
  ASSERT_FALSE(e.ok());
  EXPECT_THAT(e.status().message(), HasSubstr(" deg, FFJ3)"));
  EXPECT_THAT(e.status().message(), ::testing::Not(HasSubstr("min_motion_rad")));
}

// An offset beyond the search window is reported, not clipped to the edge.
TEST(ClockOffsetTest, OffsetOutsideTheWindowIsReported) {
  const Inputs in = MakeInputs(0.008, /*seed=*/3);
  const sim::SimulatedSession& session = in.sim.sessions.front();
  ClockOffsetOptions options;
  options.search_min_s = -0.1;
  options.search_max_s = -0.02;
  absl::StatusOr<ClockOffsetEstimate> e =
      EstimateClockOffset(session.mocap_timestamps_s, in.marker_angles_rad,
                          session.sensor_timestamps_s, in.sensor_angles_rad, options);
  ASSERT_FALSE(e.ok());
  EXPECT_THAT(e.status().message(), HasSubstr("edge of the search window"));
}

TEST(ClockOffsetTest, ValidationNamesFieldAndRule) {
  ClockOffsetOptions options;
  options.median_window = 2;
  EXPECT_THAT(options.Validate().message(),
              HasSubstr("ClockOffsetOptions.median_window = 2: must be odd"));
  options = {};
  options.search_max_s = -0.2;
  EXPECT_THAT(options.Validate().message(), HasSubstr("search_max_s"));
  EXPECT_TRUE(ClockOffsetOptions{}.Validate().ok());

  const std::vector<double> t = {0, 1, 2};
  Eigen::MatrixXd marker = Eigen::MatrixXd::Zero(1, 2);
  EXPECT_THAT(EstimateClockOffset(t, marker, t, std::vector<double>{0, 0, 0}).status().message(),
              HasSubstr("marker_angles_rad.cols() = 2"));
  const std::vector<double> unsorted = {0, 2, 1};
  marker = Eigen::MatrixXd::Zero(1, 3);
  EXPECT_THAT(EstimateClockOffset(unsorted, marker, t, std::vector<double>{0, 0, 0}).status().message(),
              HasSubstr("mocap_timestamps_s[2]"));
  EXPECT_THAT(EstimateClockOffset(t, marker, t, std::vector<double>{0, NAN, 0}).status().message(),
              HasSubstr("sensor_angles_rad[1][0]"));
}

}  // namespace
}  // namespace calib::align
