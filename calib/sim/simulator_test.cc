#include "calib/sim/simulator.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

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

// The tracking session's observed markers against `hand`'s predictions at
// the true angles and true sites, through the true transform: the per-axis
// rms in mm over inliers (a sample over 5 mm off is a ghost, 10 sigma).
struct Reprojection {
  double per_axis_rms_mm = 0;
  int64_t inliers = 0, outliers = 0;
};

Reprojection ReprojectTracking(const Simulation& sim, const ComposedModel& hand) {
  const SimulatedSession& tracking = sim.sessions[0];
  absl::StatusOr<MjDataPtr> data = hand.model.MakeData();
  EXPECT_TRUE(data.ok());
  const RigidTransform model_to_mocap = sim.truth.mocap_to_model.Inverse();
  const size_t markers = hand.spec.markers.size();
  double sum_sq = 0;
  Reprojection out;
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
      if ((seen_mm - expected_mm).norm() > 5) {
        ++out.outliers;
        continue;
      }
      sum_sq += (seen_mm - expected_mm).squaredNorm();
      ++out.inliers;
    }
  }
  out.per_axis_rms_mm = std::sqrt(sum_sq / (3.0 * std::max<int64_t>(1, out.inliers)));
  return out;
}

TEST(SimulatorTest, MarkersReprojectFromTheTruthUpToTheNoise) {
  const Reprojection r = ReprojectTracking(ShortSimulation(), Hand());
  ASSERT_GT(r.inliers, 10000);
  EXPECT_NEAR(r.per_axis_rms_mm, Short(11).mocap.noise_mm, 0.05);
  // Ghosts are rare (0.2% default): allow up to 1%.
  EXPECT_LT(r.outliers, r.inliers / 100);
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

// Issue 13's reference case: the short simulation again with the reference
// model error (0.3 mm bodies and fingertips, 0.5 deg per axis component).
SimulatorOptions WithModelError(uint64_t seed) {
  SimulatorOptions options = Short(seed);
  options.model_error = ModelErrorOptions::Reference();
  return options;
}

const Simulation& ModelErrorSimulation() {
  static const Simulation* sim = [] {
    absl::StatusOr<Simulation> s = Simulate(Hand(), WithModelError(11));
    EXPECT_TRUE(s.ok()) << s.status();
    return new Simulation(std::move(*s));
  }();
  return *sim;
}

const ComposedModel& TrueHandOf11() {
  static const ComposedModel* hand = [] {
    absl::StatusOr<ComposedModel> h = TrueHand(Hand(), ModelErrorOptions::Reference(), 11, nullptr);
    EXPECT_TRUE(h.ok()) << h.status();
    return new ComposedModel(std::move(*h));
  }();
  return *hand;
}

TEST(SimulatorTest, ModelErrorOffWritesNoModelErrorAndOnRecordsIt) {
  EXPECT_THAT(TruthToJson(ShortSimulation()), ::testing::Not(::testing::HasSubstr("model_error")));
  const Simulation& on = ModelErrorSimulation();
  const std::string json = TruthToJson(on);
  EXPECT_THAT(json, ::testing::HasSubstr("\"model_error\""));
  EXPECT_THAT(json, ::testing::HasSubstr("\"axis_tilt_sigma_deg\": 0.5"));
  EXPECT_THAT(json, ::testing::HasSubstr("\"body\": \"wrist\""));
  ASSERT_EQ(on.truth.model_error.joints.size(), Hand().spec.sensors.size());
  EXPECT_NE(on.truth.model_error.joints[0].true_axis, on.truth.model_error.joints[0].nominal_axis);
  // The truth is what TrueHand draws for the seed.
  ModelErrorTruth expected;
  ASSERT_TRUE(TrueHand(Hand(), ModelErrorOptions::Reference(), 11, &expected).ok());
  EXPECT_EQ(on.truth.model_error.bodies[3].offset_m, expected.bodies[3].offset_m);
}

TEST(SimulatorTest, ModelErrorChangesOnlyTheKinematics) {
  const Simulation& off = ShortSimulation();
  const Simulation& on = ModelErrorSimulation();
  // Sensors, jig, sites, transform and the tracking motion have their own
  // streams: the same with the model error on.
  EXPECT_EQ(on.truth.true_sites_in_body, off.truth.true_sites_in_body);
  EXPECT_EQ(on.truth.mocap_to_model.rotation, off.truth.mocap_to_model.rotation);
  EXPECT_TRUE(on.sessions[0].raw == off.sessions[0].raw);
  EXPECT_TRUE(TrueAnglesCsv(on.sessions[0]) == TrueAnglesCsv(off.sessions[0]));
  // The robot config is the nominal one a user brings.
  ASSERT_EQ(on.robot.markers.size(), off.robot.markers.size());
  for (size_t i = 0; i < on.robot.markers.size(); ++i) {
    EXPECT_EQ(on.robot.markers[i].position_m, Hand().spec.markers[i].position_m);
  }
  EXPECT_EQ(on.robot.fingertips[0].position_m, Hand().spec.fingertips[0].position_m);
  // The markers moved.
  EXPECT_FALSE(on.sessions[0].positions_mm == off.sessions[0].positions_mm);
}

TEST(SimulatorTest, ModelErrorMakesTheNominalModelMispredictTheMarkers) {
  const Simulation& sim = ModelErrorSimulation();
  const ComposedModel& true_hand = TrueHandOf11();
  // The misprediction itself, noise-free: the nominal model's markers at the
  // true angles and true sites against the true hand's.
  const SimulatedSession& tracking = sim.sessions[0];
  absl::StatusOr<MjDataPtr> nominal_data = Hand().model.MakeData();
  absl::StatusOr<MjDataPtr> true_data = true_hand.model.MakeData();
  ASSERT_TRUE(nominal_data.ok() && true_data.ok());
  Eigen::Matrix3Xd nominal_m, true_m;
  double sum_sq = 0;
  int64_t n = 0;
  for (Eigen::Index f = 0; f < tracking.true_angles_rad.cols(); f += 7) {
    Hand().MarkerPositions(tracking.true_angles_rad.col(f), sim.truth.true_sites_in_body,
                           nominal_data->get(), &nominal_m);
    true_hand.MarkerPositions(tracking.true_angles_rad.col(f), sim.truth.true_sites_in_body,
                              true_data->get(), &true_m);
    sum_sq += (nominal_m - true_m).colwise().squaredNorm().sum();
    n += nominal_m.cols();
  }
  const double rms_mm = 1e3 * std::sqrt(sum_sq / n);
  std::printf(
      "nominal vs true hand marker misprediction, seed 11: %.3f mm rms (3D), %.3f mm per axis\n",
      rms_mm, rms_mm / std::sqrt(3.0));
  EXPECT_GT(rms_mm, 0.6);
  EXPECT_LT(rms_mm, 2.0);

  // The observed markers reproject from the true hand at the noise; from the
  // nominal model they do not.
  const Reprojection true_fit = ReprojectTracking(sim, true_hand);
  const Reprojection nominal_fit = ReprojectTracking(sim, Hand());
  EXPECT_NEAR(true_fit.per_axis_rms_mm, Short(11).mocap.noise_mm, 0.05);
  EXPECT_GT(nominal_fit.per_axis_rms_mm, 1.2 * Short(11).mocap.noise_mm);
}

TEST(SimulatorTest, ModelErrorLoopContactsHoldOnTheTrueHand) {
  const Simulation& sim = ModelErrorSimulation();
  const ComposedModel& true_hand = TrueHandOf11();
  absl::StatusOr<MjDataPtr> true_data = true_hand.model.MakeData();
  absl::StatusOr<MjDataPtr> nominal_data = Hand().model.MakeData();
  ASSERT_TRUE(true_data.ok() && nominal_data.ok());
  double nominal_worst_m = 0;
  for (size_t s = 1; s < sim.sessions.size(); ++s) {
    const SimulatedSession& loop = sim.sessions[s];
    const int thumb = Hand().spec.FingertipIndex(loop.loop_fingertips[0]);
    const int finger = Hand().spec.FingertipIndex(loop.loop_fingertips[1]);
    double worst_m = 0;
    for (Eigen::Index f = 0; f < loop.true_angles_rad.cols(); f += 5) {
      const Eigen::VectorXd q = loop.true_angles_rad.col(f);
      worst_m =
          std::max(worst_m, std::abs(FingertipGap(true_hand, thumb, finger, q, true_data->get())));
      nominal_worst_m = std::max(
          nominal_worst_m, std::abs(FingertipGap(Hand(), thumb, finger, q, nominal_data->get())));
    }
    EXPECT_LT(worst_m, Short(11).loop.contact_tolerance_m) << loop.id;
  }
  // The control: the nominal model does not see the fingertips touching.
  std::printf("loop contact gap on the nominal model: worst %.3f mm\n", 1e3 * nominal_worst_m);
  EXPECT_GT(nominal_worst_m, Short(11).loop.contact_tolerance_m);
}

}  // namespace
}  // namespace calib::sim
