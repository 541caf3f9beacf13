#include "calib/sim/simulator.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>

#include "calib/testing/builtin_hand.h"

namespace calib::sim {
namespace {

const ComposedModel& Hand() { return ::calib::testing::BuiltinHand(); }

// Short sessions keep the test to seconds; the defaults are 600 s + 4 x 60 s.
SimulatorOptions Short(uint64_t seed) {
  SimulatorOptions options;
  options.seed = seed;
  options.motion.duration_s = 30;
  options.loop.duration_s = 10;
  options.loop_pairs = {{"th", "ff"}, {"th", "lf"}};
  return options;
}

const Simulation& ShortSimulation() {
  static const Simulation* sim = [] {
    absl::StatusOr<Simulation> s = Simulate(Hand(), Short(11));
    EXPECT_TRUE(s.ok()) << s.status();
    return new Simulation(std::move(*s));
  }();
  return *sim;
}

TEST(SimulatorTest, SameSeedSameBytesOtherSeedOtherData) {
  absl::StatusOr<Simulation> again = Simulate(Hand(), Short(11));
  ASSERT_TRUE(again.ok()) << again.status();
  const Simulation& first = ShortSimulation();
  EXPECT_TRUE(TruthToJson(*again) == TruthToJson(first));
  ASSERT_EQ(again->sessions.size(), first.sessions.size());
  for (size_t i = 0; i < first.sessions.size(); ++i) {
    EXPECT_TRUE(again->sessions[i].positions_mm == first.sessions[i].positions_mm);
    EXPECT_TRUE(again->sessions[i].raw == first.sessions[i].raw);
    EXPECT_TRUE(TrueAnglesCsv(again->sessions[i]) == TrueAnglesCsv(first.sessions[i]));
  }
  absl::StatusOr<Simulation> other = Simulate(Hand(), Short(12));
  ASSERT_TRUE(other.ok());
  EXPECT_FALSE(other->sessions[0].positions_mm == first.sessions[0].positions_mm);
}

TEST(SimulatorTest, SessionsHaveTheConfiguredShape) {
  const Simulation& sim = ShortSimulation();
  ASSERT_EQ(sim.sessions.size(), 3u);
  EXPECT_EQ(sim.sessions[0].id, "tracking");
  EXPECT_EQ(sim.sessions[1].id, "loop-th-ff");
  EXPECT_THAT(sim.sessions[2].loop_fingertips, ::testing::ElementsAre("th", "lf"));
  const SimulatedSession& tracking = sim.sessions[0];
  const size_t markers = Hand().spec.markers.size();
  // 480 Hz and 1 kHz for 30 s, within a sample.
  EXPECT_NEAR(tracking.mocap_timestamps_s.size(), 30 * 480, 2);
  EXPECT_NEAR(tracking.sensor_timestamps_s.size(), 30 * 1000, 2);
  EXPECT_EQ(tracking.positions_mm.size(), tracking.mocap_timestamps_s.size() * markers * 3);
  EXPECT_EQ(tracking.raw.size(), tracking.sensor_timestamps_s.size() * Hand().spec.sensors.size());
  for (uint16_t raw : tracking.raw) ASSERT_LE(raw, 4095);
  // The jig tables replaced the measured config's.
  for (size_t i = 0; i < sim.robot.sensors.size(); ++i) {
    EXPECT_GE(sim.robot.sensors[i].manual_calibration.size(), 3u);
  }
}

TEST(SimulatorTest, MarkersReprojectFromTheTruthUpToTheNoise) {
  const Simulation& sim = ShortSimulation();
  const SimulatedSession& tracking = sim.sessions[0];
  const ComposedModel& hand = Hand();
  absl::StatusOr<MjDataPtr> data = hand.model.MakeData();
  ASSERT_TRUE(data.ok());
  const RigidTransform model_to_mocap = sim.truth.mocap_to_model.Inverse();
  const size_t markers = hand.spec.markers.size();
  double sum_sq = 0;
  int64_t inliers = 0, outliers = 0;
  Eigen::Matrix3Xd model_positions;
  for (Eigen::Index f = 0; f < tracking.true_angles_rad.cols(); f += 7) {
    hand.MarkerPositions(tracking.true_angles_rad.col(f), sim.truth.true_sites_in_body, data->get(),
                         &model_positions);
    for (size_t m = 0; m < markers; ++m) {
      const size_t k = f * markers + m;
      if (!tracking.visible[k]) continue;
      const Eigen::Vector3d expected_mm = 1e3 * model_to_mocap.Apply(model_positions.col(m));
      const Eigen::Vector3d seen_mm(tracking.positions_mm[3 * k], tracking.positions_mm[3 * k + 1],
                                    tracking.positions_mm[3 * k + 2]);
      const double error_mm = (seen_mm - expected_mm).norm();
      if (error_mm > 5) {  // 10 sigma: a ghost
        ++outliers;
        continue;
      }
      sum_sq += (seen_mm - expected_mm).squaredNorm();
      ++inliers;
    }
  }
  ASSERT_GT(inliers, 10000);
  const double per_axis_rms_mm = std::sqrt(sum_sq / (3.0 * inliers));
  EXPECT_NEAR(per_axis_rms_mm, Short(11).mocap.noise_mm, 0.05);
  // Ghosts are rare (0.2% default): allow up to 1%.
  EXPECT_LT(outliers, inliers / 100);
}

TEST(SimulatorTest, LoopSessionsKeepTheFingertipsInContact) {
  const Simulation& sim = ShortSimulation();
  const ComposedModel& hand = Hand();
  absl::StatusOr<MjDataPtr> data = hand.model.MakeData();
  ASSERT_TRUE(data.ok());
  for (size_t s = 1; s < sim.sessions.size(); ++s) {
    const SimulatedSession& loop = sim.sessions[s];
    const int thumb = hand.spec.FingertipIndex(loop.loop_fingertips[0]);
    const int finger = hand.spec.FingertipIndex(loop.loop_fingertips[1]);
    double worst_m = 0;
    for (Eigen::Index f = 0; f < loop.true_angles_rad.cols(); f += 5) {
      worst_m = std::max(worst_m, std::abs(FingertipGap(hand, thumb, finger,
                                                        loop.true_angles_rad.col(f), data->get())));
    }
    EXPECT_LT(worst_m, Short(11).loop.contact_tolerance_m) << loop.id;
  }
}

TEST(SimulatorTest, OcclusionIsAsConfiguredAndClocksAreOffset) {
  const SimulatedSession& tracking = ShortSimulation().sessions[0];
  const double occluded = double(tracking.occluded_samples) / tracking.visible.size();
  // 5% on fingers and palm, 12% on the thumb's 3 of 25 markers: ~5.8% overall.
  EXPECT_GT(occluded, 0.03);
  EXPECT_LT(occluded, 0.09);
  EXPECT_DOUBLE_EQ(ShortSimulation().truth.sensor_clock_offset_s, 0.008);
  // The sensor clock starts ahead by the offset (jitter is microseconds).
  EXPECT_NEAR(tracking.sensor_timestamps_s.front() - tracking.mocap_timestamps_s.front(), 0.008,
              0.001);
}

TEST(SimulatorTest, RejectsUnknownFingertips) {
  SimulatorOptions options = Short(1);
  options.loop_pairs = {{"th", "toe"}};
  absl::StatusOr<Simulation> sim = Simulate(Hand(), options);
  EXPECT_EQ(sim.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(sim.status().message(), ::testing::HasSubstr("toe"));
}

}  // namespace
}  // namespace calib::sim
