// RunLoopTest on simulated loop-closure sessions of the built-in hand: the
// TRUE calibration closes the loop to the sensors' noise, the jig's does not.
#include "calib/pipeline/loop/loop_test.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include "calib/check.h"
#include "calib/fit/manual_calibration.h"
#include "calib/sim/simulator.h"
#include "calib/testing/builtin_hand.h"
#include "calib/testing/simulated_session.h"

namespace calib::pipeline {
namespace {

using ::testing::HasSubstr;

// CALIB_LOOP_TEST_SEED overrides it (to measure the bounds on other hands).
const uint64_t kSeed = [] {
  const char* s = std::getenv("CALIB_LOOP_TEST_SEED");
  return s != nullptr && *s != '\0' ? std::strtoull(s, nullptr, 10) : uint64_t{41};
}();

struct Fixture {
  sim::Simulation sim;
  std::vector<SessionData> sessions;  // tracking first, then the loops
  HandKinematics kin;
  std::vector<JointCalibration> truth;   // the true sensor curves
  std::vector<JointCalibration> manual;  // the jig tables
};

// Short sessions keep the test to seconds (fixed seed): a 2 s tracking
// session (unused) and 15 s loops of all four pairs.
const Fixture& Hand() {
  static const Fixture* f = [] {
    const ComposedModel& hand = calib::testing::BuiltinHand();
    sim::SimulatorOptions options;
    options.seed = kSeed;
    options.motion.duration_s = 2;
    options.loop.duration_s = 15;
    absl::StatusOr<sim::Simulation> sim = sim::Simulate(hand, options);
    CALIB_CHECK(sim.ok()) << sim.status();
    absl::StatusOr<HandKinematics> kin = HandKinematics::Create(hand);
    CALIB_CHECK(kin.ok()) << kin.status();
    absl::StatusOr<std::vector<JointCalibration>> manual = ManualCalibrations(sim->robot);
    CALIB_CHECK(manual.ok()) << manual.status();
    std::vector<JointCalibration> truth = calib::testing::TrueCalibrations(*sim);
    std::vector<SessionData> sessions = calib::testing::SessionsFromSimulation(*sim);
    return new Fixture{*std::move(sim), std::move(sessions), *std::move(kin), std::move(truth),
                       *std::move(manual)};
  }();
  return *f;
}

LoopTestOptions Aligned() { return {.clock_offset_s = Hand().sim.truth.sensor_clock_offset_s}; }

double Ms(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - since)
      .count();
}

// A copy of `s` without joint `name`'s sensor stream.
SessionData WithoutJoint(const SessionData& s, const std::string& name) {
  SessionData out = s;
  const auto it = std::find(s.joints.begin(), s.joints.end(), name);
  CALIB_CHECK(it != s.joints.end()) << name;
  const size_t drop = static_cast<size_t>(it - s.joints.begin());
  out.joints.erase(out.joints.begin() + static_cast<std::ptrdiff_t>(drop));
  out.raw.clear();
  for (size_t i = 0; i < s.raw.size(); ++i) {
    if (i % s.joints.size() != drop) out.raw.push_back(s.raw[i]);
  }
  return out;
}

// Bounds with the true calibration, from the figures printed below, measured
// over seeds 41 (default), 1..5 with 15 s per pair: the simulated contact
// itself is exact to 0.02 mm; what remains is the 1.5-count sensor noise and
// 12-bit rounding (about 0.05 deg per potentiometer joint, partly smoothed by
// the 3-sample median and the interpolation) through the ~10 joints of both
// chains at lever arms of 3-10 cm. Worst over those seeds and the four pairs:
// median 0.038 mm, p95 0.109 mm, max 0.218 mm; the bounds keep ~2x headroom.
constexpr double kTrueMedianBoundM = 0.08e-3;
constexpr double kTrueP95BoundM = 0.2e-3;
constexpr double kTrueMaxBoundM = 0.4e-3;
// The jig tables carry degrees of error (5 deg placement sigma on the thumb,
// 2 deg elsewhere): millimetres at the tips. Smallest ratio of the means over
// the same seeds and pairs: 31 (seed 2, th-mf); default seed: 144.
constexpr double kManualOverTrueMinRatio = 15;

TEST(RunLoopTest, TrueCalibrationClosesTheLoopManualDoesNot) {
  const Fixture& h = Hand();
  ASSERT_EQ(h.sessions.size(), 5u);
  std::printf("%-6s %7s %-6s %9s %9s %9s %9s %8s\n", "pair", "frames", "calib", "mean_mm",
              "median_mm", "p95_mm", "max_mm", "wall_ms");
  for (size_t i = 1; i < h.sessions.size(); ++i) {
    const SessionData& loop = h.sessions[i];
    auto t0 = std::chrono::steady_clock::now();
    absl::StatusOr<LoopTestStats> truth = RunLoopTest(h.kin, loop, h.truth, Aligned());
    const double truth_ms = Ms(t0);
    ASSERT_TRUE(truth.ok()) << truth.status();
    t0 = std::chrono::steady_clock::now();
    absl::StatusOr<LoopTestStats> manual = RunLoopTest(h.kin, loop, h.manual, Aligned());
    const double manual_ms = Ms(t0);
    ASSERT_TRUE(manual.ok()) << manual.status();
    const std::string pair = truth->thumb + "-" + truth->finger;
    for (const auto& [name, s, ms] :
         {std::tuple("true", &*truth, truth_ms), std::tuple("manual", &*manual, manual_ms)}) {
      std::printf("%-6s %7lld %-6s %9.4f %9.4f %9.4f %9.4f %8.1f\n", pair.c_str(),
                  static_cast<long long>(s->frames), name, 1e3 * s->mean_m, 1e3 * s->median_m,
                  1e3 * s->p95_m, 1e3 * s->max_m, ms);
    }
    EXPECT_EQ(truth->thumb, loop.loop_fingertips[0]);
    EXPECT_EQ(truth->finger, loop.loop_fingertips[1]);
    // Clock jitter may put the first or last frame just outside the sensor span.
    EXPECT_GE(truth->frames, loop.num_frames() - 2);
    EXPECT_LE(truth->median_m, truth->p95_m);
    EXPECT_LE(truth->p95_m, truth->max_m);
    EXPECT_LT(truth->median_m, kTrueMedianBoundM) << pair;
    EXPECT_LT(truth->p95_m, kTrueP95BoundM) << pair;
    EXPECT_LT(truth->max_m, kTrueMaxBoundM) << pair;
    EXPECT_GT(manual->mean_m, kManualOverTrueMinRatio * truth->mean_m) << pair;
  }
}

TEST(RunLoopTest, MaxFramesTakesAnEvenSubsetWithTheSameFigures) {
  const Fixture& h = Hand();
  LoopTestOptions options = Aligned();
  absl::StatusOr<LoopTestStats> all = RunLoopTest(h.kin, h.sessions[1], h.manual, options);
  options.max_frames = 500;
  absl::StatusOr<LoopTestStats> some = RunLoopTest(h.kin, h.sessions[1], h.manual, options);
  ASSERT_TRUE(all.ok() && some.ok());
  EXPECT_EQ(some->frames, 500);
  // The manual error varies smoothly with the pose: 500 frames over 15 s see it all.
  EXPECT_NEAR(some->mean_m, all->mean_m, 0.05 * all->mean_m);
  EXPECT_LE(some->max_m, all->max_m);
}

TEST(RunLoopTest, SeriesIsAnEvenSubsetOfTheFramesErrors) {
  const Fixture& h = Hand();
  LoopTestOptions options = Aligned();
  options.max_frames = 2000;
  absl::StatusOr<LoopTestStats> none = RunLoopTest(h.kin, h.sessions[1], h.manual, options);
  options.series_max_points = 400;
  absl::StatusOr<LoopTestStats> manual = RunLoopTest(h.kin, h.sessions[1], h.manual, options);
  absl::StatusOr<LoopTestStats> truth = RunLoopTest(h.kin, h.sessions[1], h.truth, options);
  ASSERT_TRUE(none.ok() && manual.ok() && truth.ok());
  EXPECT_TRUE(none->series_time_s.empty());
  EXPECT_TRUE(none->series_error_m.empty());
  ASSERT_EQ(manual->series_time_s.size(), 400u);
  ASSERT_EQ(manual->series_error_m.size(), 400u);
  // Any calibration of the same session and options: the same frames.
  EXPECT_EQ(truth->series_time_s, manual->series_time_s);
  // In time order over the session, on its mocap clock; each point is one
  // of the frames' errors, so none exceeds the maximum.
  const std::vector<double>& t = manual->series_time_s;
  EXPECT_TRUE(std::is_sorted(t.begin(), t.end()));
  EXPECT_LT(t.front() - h.sessions[1].mocap_timestamps_s.front(), 0.05);
  EXPECT_LT(h.sessions[1].mocap_timestamps_s.back() - t.back(), 0.1);
  double sum = 0;
  for (double e : manual->series_error_m) {
    EXPECT_LE(e, manual->max_m);
    sum += e;
  }
  // The manual error varies smoothly with the pose: 400 points see it all.
  EXPECT_NEAR(sum / 400, manual->mean_m, 0.05 * manual->mean_m);
  EXPECT_LT(*std::max_element(truth->series_error_m.begin(), truth->series_error_m.end()),
            kTrueMaxBoundM);
  // Fewer frames than points: every frame, once.
  options.max_frames = 50;
  absl::StatusOr<LoopTestStats> few = RunLoopTest(h.kin, h.sessions[1], h.manual, options);
  ASSERT_TRUE(few.ok());
  EXPECT_EQ(few->series_time_s.size(), 50u);
}

TEST(RunLoopTest, IsBlindToTheClockOffset) {
  // Every pose of a loop session is a contact pose, so with the true curves
  // reading the sensors 50 ms late gives other contact poses, not a larger
  // error: the loop test cannot check time alignment (the tracking session
  // must).
  const Fixture& h = Hand();
  LoopTestOptions options = Aligned();
  absl::StatusOr<LoopTestStats> aligned = RunLoopTest(h.kin, h.sessions[1], h.truth, options);
  options.clock_offset_s += 0.05;
  absl::StatusOr<LoopTestStats> late = RunLoopTest(h.kin, h.sessions[1], h.truth, options);
  ASSERT_TRUE(aligned.ok() && late.ok());
  std::printf("th-ff true calibration: mean %.4f mm aligned, %.4f mm 50 ms late\n",
              1e3 * aligned->mean_m, 1e3 * late->mean_m);
  EXPECT_NEAR(late->mean_m, aligned->mean_m, 0.1 * aligned->mean_m);
  EXPECT_LT(late->frames, aligned->frames);  // the last 50 ms fall outside the span
}

TEST(RunLoopTest, RejectsBadOptions) {
  const Fixture& h = Hand();
  LoopTestOptions options;
  options.max_frames = -1;
  absl::StatusOr<LoopTestStats> s = RunLoopTest(h.kin, h.sessions[1], h.truth, options);
  EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.status().message(), HasSubstr("max_frames = -1"));
  options = {.clock_offset_s = std::nan("")};
  s = RunLoopTest(h.kin, h.sessions[1], h.truth, options);
  EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.status().message(), HasSubstr("clock_offset_s"));
  options = {.series_max_points = -3};
  s = RunLoopTest(h.kin, h.sessions[1], h.truth, options);
  EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.status().message(), HasSubstr("series_max_points = -3"));
}

TEST(RunLoopTest, RejectsATrackingSession) {
  const Fixture& h = Hand();
  absl::StatusOr<LoopTestStats> s = RunLoopTest(h.kin, h.sessions[0], h.truth, Aligned());
  EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.status().message(), HasSubstr("not a LOOP_CLOSURE session"));
}

TEST(RunLoopTest, RejectsUnknownOrRepeatedFingertips) {
  const Fixture& h = Hand();
  SessionData loop = h.sessions[1];
  loop.loop_fingertips = {"th", "xf"};
  absl::StatusOr<LoopTestStats> s = RunLoopTest(h.kin, loop, h.truth, Aligned());
  EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.status().message(), HasSubstr("loop_fingertips[1] = \"xf\""));
  loop.loop_fingertips = {"th", "th"};
  s = RunLoopTest(h.kin, loop, h.truth, Aligned());
  EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.status().message(), HasSubstr("twice"));
  loop.loop_fingertips = {"th"};
  s = RunLoopTest(h.kin, loop, h.truth, Aligned());
  EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(RunLoopTest, RejectsACalibrationOfTheWrongSize) {
  const Fixture& h = Hand();
  std::vector<JointCalibration> short_calibration(h.truth.begin(), h.truth.end() - 1);
  absl::StatusOr<LoopTestStats> s = RunLoopTest(h.kin, h.sessions[1], short_calibration, Aligned());
  EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.status().message(), HasSubstr("calibration has 23 joints"));
}

TEST(RunLoopTest, NamesAMissingJointStream) {
  const Fixture& h = Hand();
  absl::StatusOr<LoopTestStats> s =
      RunLoopTest(h.kin, WithoutJoint(h.sessions[1], "THJ4"), h.truth, Aligned());
  EXPECT_EQ(s.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(s.status().message(), HasSubstr("joint THJ4 moves fingertip \"th\""));
  s = RunLoopTest(h.kin, WithoutJoint(h.sessions[1], "FFJ2"), h.truth, Aligned());
  EXPECT_EQ(s.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(s.status().message(), HasSubstr("joint FFJ2 moves fingertip \"ff\""));
  // A joint moving neither tip is not needed.
  s = RunLoopTest(h.kin, WithoutJoint(h.sessions[1], "LFJ5"), h.truth, Aligned());
  EXPECT_TRUE(s.ok()) << s.status();
}

TEST(RunLoopTest, FailsWhenNoFrameLiesInTheSensorSpan) {
  const Fixture& h = Hand();
  LoopTestOptions options = Aligned();
  options.clock_offset_s = 100;  // reads the sensors 100 s after the session ended
  absl::StatusOr<LoopTestStats> s = RunLoopTest(h.kin, h.sessions[1], h.truth, options);
  EXPECT_EQ(s.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(s.status().message(), HasSubstr("within the sensor stream's span"));
}

TEST(RunLoopTest, RejectsInvalidSessionData) {
  const Fixture& h = Hand();
  SessionData loop = h.sessions[1];
  loop.raw.pop_back();
  absl::StatusOr<LoopTestStats> s = RunLoopTest(h.kin, loop, h.truth, Aligned());
  EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.status().message(), HasSubstr("raw has"));
}

}  // namespace
}  // namespace calib::pipeline
