// CheckLoopConsistency on simulated loop sessions of the built-in hand: with
// the true curves on the true model the contact residual is the sensors'
// noise; with fingertips 0.5 mm (per axis) off the model it is not.
#include "calib/pipeline/loop/loop_consistency.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstdio>
#include <string>
#include <utility>
#include <vector>

#include "calib/check.h"
#include "calib/sim/simulator.h"
#include "calib/testing/builtin_hand.h"
#include "calib/testing/simulated_session.h"

namespace calib::pipeline {
namespace {

using ::testing::HasSubstr;

struct Fixture {
  sim::Simulation sim;
  std::vector<SessionData> sessions;
  std::vector<JointCalibration> truth;
};

// Short loops of all four pairs (fixed seed); fingertip_error_m moves the
// true hand's fingertips off the nominal model.
Fixture Simulate(double fingertip_error_m) {
  sim::SimulatorOptions options;
  options.seed = 43;
  options.motion.duration_s = 2;
  options.loop.duration_s = 10;
  options.model_error.fingertip_position_sigma_m = fingertip_error_m;
  absl::StatusOr<sim::Simulation> sim = sim::Simulate(calib::testing::BuiltinHand(), options);
  CALIB_CHECK(sim.ok()) << sim.status();
  std::vector<JointCalibration> truth = calib::testing::TrueCalibrations(*sim);
  std::vector<SessionData> sessions = calib::testing::SessionsFromSimulation(*sim);
  return {*std::move(sim), std::move(sessions), std::move(truth)};
}

const HandKinematics& Kin() {
  static const HandKinematics* kin = [] {
    absl::StatusOr<HandKinematics> k = HandKinematics::Create(calib::testing::BuiltinHand());
    CALIB_CHECK(k.ok()) << k.status();
    return new HandKinematics(*std::move(k));
  }();
  return *kin;
}

std::vector<LoopConsistency> CheckAll(const Fixture& f) {
  const std::vector<std::vector<SigmaPoint>> no_bands(f.truth.size());
  LoopConsistencyOptions o;
  o.clock_offset_s = f.sim.truth.sensor_clock_offset_s;
  std::vector<LoopConsistency> out;
  for (const SessionData& s : f.sessions) {
    if (s.kind != SessionKind::kLoopClosure) continue;
    absl::StatusOr<LoopConsistency> c = CheckLoopConsistency(Kin(), s, f.truth, no_bands, o);
    CALIB_CHECK(c.ok()) << c.status();
    std::printf("fingertip error %.1f mm: %s-%s rms %.3f mm, noise %.3f mm, ratio %.2f%s\n",
                1e3 * f.sim.truth.model_error_options.fingertip_position_sigma_m, c->thumb.c_str(),
                c->finger.c_str(), 1e3 * c->rms_m, 1e3 * c->noise_part_m, c->noise_ratio,
                c->mismatch ? " mismatch" : "");
    out.push_back(*c);
  }
  return out;
}

TEST(LoopConsistency, RightModelAndCurvesLeaveOnlyTheNoise) {
  const Fixture f = Simulate(0);
  const std::vector<LoopConsistency> pairs = CheckAll(f);
  ASSERT_EQ(pairs.size(), 4u);
  for (const LoopConsistency& c : pairs) {
    EXPECT_GT(c.noise_ratio, 0.6) << c.thumb << "-" << c.finger;
    EXPECT_LT(c.noise_ratio, 1.4) << c.thumb << "-" << c.finger;
    EXPECT_FALSE(c.mismatch) << c.thumb << "-" << c.finger;
    EXPECT_EQ(c.curve_part_m, 0);  // no bands given
  }
  EXPECT_EQ(LoopMismatchWarning(pairs), std::nullopt);
}

TEST(LoopConsistency, FingertipsOffTheModelMismatch) {
  const Fixture f = Simulate(0.0005);
  const std::vector<LoopConsistency> pairs = CheckAll(f);
  int mismatched = 0;
  for (const LoopConsistency& c : pairs) mismatched += c.mismatch;
  EXPECT_GE(mismatched, 3);
  const std::optional<std::string> w = LoopMismatchWarning(pairs);
  ASSERT_TRUE(w.has_value());
  EXPECT_THAT(*w, HasSubstr("model_mismatch: the fingertips do not meet"));
  EXPECT_THAT(*w, HasSubstr("fingertip"));
}

TEST(LoopConsistency, SampleNoiseMatchesTheSimulatedSensors) {
  const Fixture f = Simulate(0);
  const SessionData& loop = f.sessions.back();
  ASSERT_EQ(loop.kind, SessionKind::kLoopClosure);
  for (size_t c = 0; c < loop.joints.size(); ++c) {
    const double estimate = SampleNoiseCounts(loop, static_cast<int>(c));
    // Every simulated sensor has the same noise (TrueSensorOptions).
    const double truth = f.sim.truth.sensors.front().noise_counts();
    EXPECT_NEAR(estimate, truth, 0.3 * truth) << loop.joints[c];
  }
}

TEST(LoopConsistency, BandIsInterpolatedAndHeldBeyondItsEnds) {
  const std::vector<SigmaPoint> band = {{100, 1.0}, {200, 3.0}};
  const double rad = M_PI / 180;
  EXPECT_DOUBLE_EQ(BandSigmaRad(band, 50), 1.0 * rad);
  EXPECT_DOUBLE_EQ(BandSigmaRad(band, 150), 2.0 * rad);
  EXPECT_DOUBLE_EQ(BandSigmaRad(band, 300), 3.0 * rad);
  EXPECT_EQ(BandSigmaRad({}, 150), 0);
}

TEST(LoopConsistencyOptions, ValidateNamesFieldValueRule) {
  LoopConsistencyOptions o;
  o.mismatch_ratio = 1;
  EXPECT_THAT(std::string(o.Validate().message()), HasSubstr("mismatch_ratio = 1"));
  o = {};
  o.max_frames = 0;
  EXPECT_THAT(std::string(o.Validate().message()), HasSubstr("max_frames = 0"));
  o = {};
  o.min_excess_m = -1;
  EXPECT_THAT(std::string(o.Validate().message()), HasSubstr("min_excess_m = -1"));
}

}  // namespace
}  // namespace calib::pipeline
