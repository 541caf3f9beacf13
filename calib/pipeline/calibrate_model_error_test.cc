// The pipeline on a hand that does not match its MJCF (the simulator's
// model error, issue-13 sizes) and on one that does: the consistency check
// raises model_mismatch only on the first, identification runs only there,
// and it brings the curves closer to the truth than the nominal model.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>

#include "calib/pipeline/calibrate.h"
#include "calib/check.h"
#include "calib/sim/simulator.h"
#include "calib/testing/builtin_hand.h"
#include "calib/testing/simulated_session.h"
#include "calib/testing/truth_error.h"

namespace calib::pipeline {
namespace {

using ::testing::HasSubstr;

struct SimulatedRun {
  sim::Simulation sim;
  std::vector<SessionData> sessions;
};

SimulatedRun Simulated(bool model_error) {
  sim::SimulatorOptions o;
  o.seed = 41;
  o.motion.duration_s = 90;
  o.loop.duration_s = 20;
  o.loop_pairs = {{"th", "ff"}, {"th", "mf"}, {"th", "lf"}};
  if (model_error) o.model_error = sim::ModelErrorOptions::Reference();
  absl::StatusOr<sim::Simulation> s = sim::Simulate(testing::BuiltinHand(), o);
  CALIB_CHECK(s.ok()) << s.status();
  SimulatedRun r{*std::move(s), {}};
  r.sessions = testing::SessionsFromSimulation(r.sim);
  return r;
}

bool HasWarning(const CalibrationResult& r, std::string_view prefix) {
  return std::any_of(r.warnings.begin(), r.warnings.end(),
                     [&](const std::string& w) { return w.rfind(prefix, 0) == 0; });
}

// Mean over the joints of the curve's RMS error against the truth (deg).
double MeanErrorDeg(const SimulatedRun& run, const CalibrationResult& r) {
  double sum = 0;
  for (size_t k = 0; k < r.calibration.size(); ++k) {
    sum += testing::CurveErrorVsTruthDeg(run.sim.truth.sensors[k], r.calibration[k]);
  }
  return sum / static_cast<double>(r.calibration.size());
}

TEST(CalibrateModelError, CleanHandRaisesNoMismatchAndIdentifiesNothing) {
  const SimulatedRun run = Simulated(false);
  absl::StatusOr<CalibrationResult> r = Calibrate(testing::BuiltinHand(), run.sessions, {}, nullptr);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_FALSE(r->tracking.consistency.mismatch);
  EXPECT_FALSE(r->tracking.kinematics.has_value());
  EXPECT_FALSE(HasWarning(*r, "model_mismatch")) << ::testing::PrintToString(r->warnings);
}

TEST(CalibrateModelError, MismatchIsRaisedAndIdentificationImprovesTheCurves) {
  const SimulatedRun run = Simulated(true);
  CalibrationOptions off;
  off.tracking.identification = KinematicIdentification::kOff;
  absl::StatusOr<CalibrationResult> nominal =
      Calibrate(testing::BuiltinHand(), run.sessions, off, nullptr);
  ASSERT_TRUE(nominal.ok()) << nominal.status();
  absl::StatusOr<CalibrationResult> identified =
      Calibrate(testing::BuiltinHand(), run.sessions, {}, nullptr);
  ASSERT_TRUE(identified.ok()) << identified.status();

  // Without identification the result says the model is wrong and what to do.
  ASSERT_TRUE(nominal->tracking.consistency.mismatch);
  auto warning = std::find_if(nominal->warnings.begin(), nominal->warnings.end(),
                              [](const std::string& w) { return w.rfind("model_mismatch", 0) == 0; });
  ASSERT_NE(warning, nominal->warnings.end());
  EXPECT_THAT(*warning, HasSubstr("distal"));
  EXPECT_THAT(*warning, HasSubstr("turn it on"));

  // With it (the default), it ran, the corrected model fits, and says so.
  ASSERT_TRUE(identified->tracking.kinematics.has_value());
  ASSERT_TRUE(identified->tracking.corrected_consistency.has_value());
  EXPECT_FALSE(identified->tracking.corrected_consistency->mismatch);
  EXPECT_TRUE(HasWarning(*identified, "model_mismatch"));
  EXPECT_GT(identified->tracking.kinematics->analysis.identified_rank, 0);
  const double before = MeanErrorDeg(run, *nominal), after = MeanErrorDeg(run, *identified);
  std::printf("mean joint error vs truth: nominal model %.3f deg, identified %.3f deg\n", before,
              after);
  EXPECT_LT(after, 0.8 * before);
}

}  // namespace
}  // namespace calib::pipeline
