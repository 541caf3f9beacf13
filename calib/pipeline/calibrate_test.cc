// The whole pipeline against the simulator's truth, on short sessions of the
// built-in hand, and its answers to degenerate input.
#include "calib/pipeline/calibrate.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "calib/robot_spec_proto.h"
#include "calib/sim/simulator.h"
#include "calib/testing/builtin_hand.h"
#include "calib/testing/simulated_session.h"
#include "calib/testing/truth_error.h"

namespace calib::pipeline {
namespace {

constexpr double kDeg = M_PI / 180;

struct SimulatedRun {
  sim::Simulation sim;
  std::vector<SessionData> sessions;
  absl::StatusOr<CalibrationResult> result;
};

sim::SimulatorOptions Short(uint64_t seed) {
  sim::SimulatorOptions o;
  o.seed = seed;
  o.motion.duration_s = 60;
  o.loop.duration_s = 20;
  o.loop_pairs = {{"th", "ff"}, {"th", "mf"}, {"th", "lf"}};
  return o;
}

CalibrationOptions Fast() {
  CalibrationOptions o;
  o.tracking.max_alternation_frames = 2000;
  return o;
}

const SimulatedRun& Reference() {
  static const SimulatedRun* run = [] {
    auto* r = new SimulatedRun;
    absl::StatusOr<sim::Simulation> sim = sim::Simulate(testing::BuiltinHand(), Short(31));
    if (!sim.ok()) std::abort();
    r->sim = *std::move(sim);
    r->sessions = testing::SessionsFromSimulation(r->sim);
    r->result = Calibrate(testing::BuiltinHand(), r->sessions, Fast(), nullptr);
    return r;
  }();
  return *run;
}

double ErrorVsTruthDeg(const sim::TrueSensor& s, const JointCalibration& c) {
  return testing::CurveErrorVsTruthDeg(s, c);
}

TEST(Calibrate, ShortSessionsMatchTruth) {
  const SimulatedRun& run = Reference();
  ASSERT_TRUE(run.result.ok()) << run.result.status();
  const CalibrationResult& r = *run.result;
  auto manual = ManualCalibrations(run.sim.robot);
  ASSERT_TRUE(manual.ok());
  std::printf("%-5s %-4s %8s %8s %8s %7s %6s %s\n", "joint", "kind", "manual", "new", "resid",
              "samples", "cover", "status");
  double worst_finger = 0;
  for (size_t k = 0; k < r.joints.size(); ++k) {
    const JointResult& j = r.joints[k];
    const double before = ErrorVsTruthDeg(run.sim.truth.sensors[k], (*manual)[k]);
    const double after = ErrorVsTruthDeg(run.sim.truth.sensors[k], r.calibration[k]);
    std::printf("%-5s %-4s %8.3f %8.3f %8.3f %7d %6.2f %s%s\n", j.joint.c_str(),
                j.kind == SensorKind::kHall ? "hall" : "pot", before, after, j.residual_rms_deg,
                j.num_samples, j.covered_range_fraction, JointStatusName(j.status).data(),
                j.loop_corrected ? " +loop" : "");
    EXPECT_EQ(j.status, JointStatus::kOk) << j.joint << ": " << j.message;
    // The plot's data points are real (raw, marker angle) pairs: they scatter
    // about the fitted curve by the per-frame angle noise (a few degrees).
    ASSERT_FALSE(j.fit_samples.empty()) << j.joint;
    EXPECT_LE(j.fit_samples.size(), static_cast<size_t>(Fast().max_plot_samples)) << j.joint;
    std::vector<double> scatter_deg;
    for (const CalibrationPoint& p : j.fit_samples) {
      scatter_deg.push_back(std::abs(r.calibration[k].AngleDegFromRaw(p.raw) - p.angle_deg));
    }
    std::nth_element(scatter_deg.begin(), scatter_deg.begin() + scatter_deg.size() / 2,
                     scatter_deg.end());
    EXPECT_LT(scatter_deg[scatter_deg.size() / 2], 3.0) << j.joint;
    // Raw values beyond the jig table (the driver would extrapolate) are
    // reported: the simulated jig tables stop short of the joints' ranges.
    bool warned = false;
    for (const std::string& w : j.warnings) warned |= w.rfind("raw_outside_table", 0) == 0;
    EXPECT_EQ(warned, j.raw_outside_table_fraction > Fast().raw_outside_table_warning_fraction)
        << j.joint;
    if (j.joint.rfind("TH", 0) != 0 && j.joint.rfind("WR", 0) != 0) {
      worst_finger = std::max(worst_finger, after);
    }
  }
  std::printf("clock offset %.3f ms (true %.3f), residual %.3f mm, %d iterations\n",
              1e3 * r.clock_offset_s, 1e3 * run.sim.truth.sensor_clock_offset_s,
              1e3 * r.residual_rms_m, r.tracking.rounds);
  std::vector<Stage> timed;
  for (const StageTime& t : r.stage_times) {
    std::printf("  %-14s %.2f s\n", StageName(t.stage).data(), t.seconds);
    timed.push_back(t.stage);
  }
  EXPECT_THAT(timed,
              ::testing::ElementsAre(Stage::kTimeAlignment, Stage::kAlignment, Stage::kClockOffset,
                                     Stage::kSensorFit, Stage::kRefinement, Stage::kLoopClosure, Stage::kUncertainty,
                                     Stage::kValidation));
  for (const LoopValidation& v : r.loop_test) {
    std::printf("loop %s-%s: manual mean %.2f p95 %.2f mm, new mean %.2f p95 %.2f mm\n",
                v.manual.thumb.c_str(), v.manual.finger.c_str(), 1e3 * v.manual.mean_m,
                1e3 * v.manual.p95_m, 1e3 * v.calibrated.mean_m, 1e3 * v.calibrated.p95_m);
    EXPECT_LT(v.calibrated.mean_m, v.manual.mean_m) << v.session_id;
    // The contact error over time, for the report's figure.
    EXPECT_EQ(v.calibrated.series_time_s.size(),
              std::min<size_t>(v.calibrated.frames, Fast().max_plot_samples))
        << v.session_id;
    EXPECT_EQ(v.manual.series_error_m.size(), v.calibrated.series_time_s.size()) << v.session_id;
  }
  for (const std::string& w : r.warnings) std::printf("warning: %s\n", w.c_str());
  EXPECT_TRUE(r.clock_offset_estimated);
  EXPECT_NEAR(r.clock_offset_s, run.sim.truth.sensor_clock_offset_s, 1e-3);
  // Sites: within 1 mm, except the forearm's, which share the wrist's gauge
  // (only their own 2 mm priors fix the transform's rotation about WRJ2's
  // axis); the result says so with a weak_zero warning on WRJ2.
  double worst_site = 0, worst_forearm = 0;
  for (size_t m = 0; m < r.sites.size(); ++m) {
    const double e = (r.sites[m] - run.sim.truth.true_sites_in_body[m]).norm();
    if (run.sim.robot.markers[m].body == "forearm") {
      worst_forearm = std::max(worst_forearm, e);
    } else {
      worst_site = std::max(worst_site, e);
    }
  }
  std::printf("worst site error %.3f mm (forearm %.3f mm), worst finger joint %.3f deg\n",
              1e3 * worst_site, 1e3 * worst_forearm, worst_finger);
  EXPECT_LT(worst_site, 1e-3);
  EXPECT_LT(worst_forearm, 5e-3);
  EXPECT_LT(worst_finger, 0.5);
  const JointResult& wrj2 = r.joints[run.sim.robot.SensorIndex("WRJ2")];
  ASSERT_FALSE(wrj2.warnings.empty());
  EXPECT_EQ(wrj2.warnings.front().rfind("weak_zero", 0), 0u) << wrj2.warnings.front();
  EXPECT_GT(wrj2.zero_gauge_sigma_deg, 0.25);
  EXPECT_GE(wrj2.zero_sigma_deg, wrj2.zero_gauge_sigma_deg);  // the fit's share adds to it
  EXPECT_LT(r.joints[run.sim.robot.SensorIndex("FFJ3")].zero_gauge_sigma_deg, 1e-9);
}

// The built-in hand with the given prior sigma on its hand-placed markers
// and on its extension-tip markers.
ComposedModel HandWithPriors(double hand_placed_sigma_m, double extension_sigma_m) {
  const std::string dir = testing::ModelsDir() + "/shadow_hand/";
  absl::StatusOr<RobotSpec> spec = RobotSpecFromJsonFile(dir + "robot.json");
  if (!spec.ok()) std::abort();
  for (MarkerSpec& m : spec->markers) {
    m.position_sigma_m = m.extension.empty() ? hand_placed_sigma_m : extension_sigma_m;
  }
  absl::StatusOr<ComposedModel> c = ComposeModelFromFile(dir + "hand.xml", *spec, {});
  if (!c.ok()) std::abort();
  return *std::move(c);
}

// The gauge test (docs/design.md): hand-placed sites 8 mm off their measured
// positions (3x the simulator's default; the priors say 8 mm), extension
// tips within their machined 0.2 mm. The J1 zeros, which markers alone
// cannot tell from a rotation of the extension tip's site, must still come
// out right because the extension priors fix them. The control loosens the
// extension priors to 8 mm too: then nothing fixes those zeros, and they
// stay near the manual calibration's error, so the test can fail.
TEST(Calibrate, ExtensionPriorsFixTheGaugeWhenSitesAreFarOff) {
  sim::SimulatorOptions o = Short(23);
  o.loop_pairs.clear();
  o.sites.hand_placed_sigma_m = 0.008;
  CalibrationOptions co = Fast();
  co.clock_offset_s = o.clocks.sensor_offset_s;
  auto worst_j1_offset_deg = [&](const ComposedModel& hand) -> double {
    absl::StatusOr<sim::Simulation> sim = sim::Simulate(hand, o);
    EXPECT_TRUE(sim.ok()) << sim.status();
    if (!sim.ok()) return INFINITY;
    absl::StatusOr<CalibrationResult> r =
        Calibrate(hand, testing::SessionsFromSimulation(*sim), co, nullptr);
    EXPECT_TRUE(r.ok()) << r.status();
    if (!r.ok()) return INFINITY;
    double worst = 0;
    for (const char* joint : {"FFJ1", "MFJ1", "RFJ1", "LFJ1", "THJ1"}) {
      const int k = hand.spec.SensorIndex(joint);
      const sim::TrueSensor& truth = sim->truth.sensors[k];
      const double mid = 0.5 * (truth.range().lower_rad + truth.range().upper_rad);
      const double offset =
          (r->calibration[k].AngleRadFromRaw(truth.RawFromAngle(mid)) - mid) / kDeg;
      std::printf(" %s %+.3f", joint, offset);
      worst = std::max(worst, std::abs(offset));
    }
    std::printf("\n");
    return worst;
  };
  const double tight = worst_j1_offset_deg(HandWithPriors(0.008, 0.0002));
  const double loose = worst_j1_offset_deg(HandWithPriors(0.008, 0.008));
  std::printf("worst J1 zero error: %.3f deg with extension priors, %.3f deg without\n", tight,
              loose);
  EXPECT_LT(tight, 0.4);
  EXPECT_GT(loose, 2 * tight);
}

TEST(Calibrate, NeedsATrackingSession) {
  const SimulatedRun& run = Reference();
  std::vector<SessionData> loops(run.sessions.begin() + 1, run.sessions.end());
  absl::StatusOr<CalibrationResult> r = Calibrate(testing::BuiltinHand(), loops, Fast(), nullptr);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(r.status().message().find("TRACKING"), std::string::npos) << r.status();
}

// The first `frames` frames and the sensor samples up to their end.
SessionData Truncated(const SessionData& s, int64_t frames) {
  SessionData t = s;
  const size_t m = s.marker_ids.size();
  t.mocap_timestamps_s.resize(frames);
  t.positions_m.resize(frames * m * 3);
  t.visible.resize(frames * m);
  return t;
}

TEST(Calibrate, TooFewFramesIsAnError) {
  const SimulatedRun& run = Reference();
  std::vector<SessionData> s = {Truncated(run.sessions[0], 30)};
  CalibrationOptions o = Fast();
  o.clock_offset_s = 0.008;
  absl::StatusOr<CalibrationResult> r = Calibrate(testing::BuiltinHand(), s, o, nullptr);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(r.status().message().find("too few frames"), std::string::npos) << r.status();
}

// A marker never visible: a warning naming it, and the joint only it
// observes (FFJ1, whose one distal marker is ff_ext) is "unobserved" and
// keeps its manual calibration. A joint that never moved fails its fit with
// the reason. The rest still calibrates.
TEST(Calibrate, DegenerateJointsAreFlaggedNotGarbage) {
  const SimulatedRun& run = Reference();
  SessionData s = Truncated(run.sessions[0], 9600);  // 20 s
  const int ff_ext = 5;
  ASSERT_EQ(s.marker_ids[ff_ext], "ff_ext");
  for (int64_t f = 0; f < s.num_frames(); ++f) s.visible[f * s.num_markers() + ff_ext] = 0;
  int mfj3 = -1;
  for (int c = 0; c < s.num_joints(); ++c) mfj3 = s.joints[c] == "MFJ3" ? c : mfj3;
  ASSERT_GE(mfj3, 0);
  for (int64_t i = 0; i < s.num_samples(); ++i) s.raw[i * s.num_joints() + mfj3] = 2000;
  CalibrationOptions o = Fast();
  o.clock_offset_s = run.sim.truth.sensor_clock_offset_s;
  absl::StatusOr<CalibrationResult> r = Calibrate(testing::BuiltinHand(), {s}, o, nullptr);
  ASSERT_TRUE(r.ok()) << r.status();
  bool warned = false;
  for (const std::string& w : r->warnings) warned |= w.find("marker ff_ext was never visible") == 0;
  EXPECT_TRUE(warned);
  const RobotSpec& spec = testing::BuiltinHand().spec;
  const JointResult& ffj1 = r->joints[spec.SensorIndex("FFJ1")];
  EXPECT_EQ(ffj1.status, JointStatus::kUnobserved) << ffj1.message;
  EXPECT_EQ(r->calibration[spec.SensorIndex("FFJ1")].source(), JointCalibration::Source::kManual);
  const JointResult& mf = r->joints[spec.SensorIndex("MFJ3")];
  EXPECT_EQ(mf.status, JointStatus::kFitFailed);
  EXPECT_NE(mf.message.find("never moved"), std::string::npos) << mf.message;
  EXPECT_EQ(r->joints[spec.SensorIndex("RFJ3")].status, JointStatus::kOk);
}

// An alignment stopped by its iteration cap says so in the result, naming
// its stage; the reference run, with the default cap, does not.
TEST(Calibrate, AnAlignmentCapReachedIsANotConvergedWarning) {
  const SimulatedRun& run = Reference();
  ASSERT_TRUE(run.result.ok()) << run.result.status();
  for (const std::string& w : run.result->warnings) {
    EXPECT_EQ(w.find("not_converged: alignment"), std::string::npos) << w;
  }
  CalibrationOptions o = Fast();
  o.clock_offset_s = run.sim.truth.sensor_clock_offset_s;
  o.tracking.max_alternation_rounds = 1;
  const SessionData s = Truncated(run.sessions[0], 9600);  // 20 s
  absl::StatusOr<CalibrationResult> r = Calibrate(testing::BuiltinHand(), {s}, o, nullptr);
  ASSERT_TRUE(r.ok()) << r.status();
  bool warned = false;
  for (const std::string& w : r->warnings) {
    warned |= w.find("not_converged: alignment stopped at its cap of 1 iterations") == 0;
  }
  EXPECT_TRUE(warned);
}

// Likewise loop closure, through the stage's warning plumbing ("loop
// closure: " + the fit's warning).
TEST(Calibrate, ALoopClosureCapReachedIsANotConvergedWarning) {
  const SimulatedRun& run = Reference();
  ASSERT_TRUE(run.result.ok()) << run.result.status();
  for (const std::string& w : run.result->warnings) {
    EXPECT_EQ(w.find("not_converged"), std::string::npos) << w;
  }
  std::vector<SessionData> sessions = run.sessions;
  sessions[0] = Truncated(run.sessions[0], 9600);  // 20 s
  CalibrationOptions o = Fast();
  o.clock_offset_s = run.sim.truth.sensor_clock_offset_s;
  o.loop_closure.max_iterations = 1;
  absl::StatusOr<CalibrationResult> r = Calibrate(testing::BuiltinHand(), sessions, o, nullptr);
  ASSERT_TRUE(r.ok()) << r.status();
  bool warned = false;
  for (const std::string& w : r->warnings) {
    warned |= w.rfind("loop closure: not_converged: the fit stopped after 1 iterations", 0) == 0;
  }
  EXPECT_TRUE(warned);
}

// A thumb base joint whose tracking fit cannot run still gets its loop
// closure correction, but on top of the jig table: the result says so.
TEST(Calibrate, LoopClosureOnAKeptManualTableIsFlagged) {
  const SimulatedRun& run = Reference();
  std::vector<SessionData> sessions = run.sessions;
  sessions[0] = Truncated(run.sessions[0], 9600);  // 20 s
  SessionData& s = sessions[0];
  int thj5 = -1;
  for (int c = 0; c < s.num_joints(); ++c) thj5 = s.joints[c] == "THJ5" ? c : thj5;
  ASSERT_GE(thj5, 0);
  for (int64_t i = 0; i < s.num_samples(); ++i) s.raw[i * s.num_joints() + thj5] = 2000;
  CalibrationOptions o = Fast();
  o.clock_offset_s = run.sim.truth.sensor_clock_offset_s;
  absl::StatusOr<CalibrationResult> r = Calibrate(testing::BuiltinHand(), sessions, o, nullptr);
  ASSERT_TRUE(r.ok()) << r.status();
  const RobotSpec& spec = testing::BuiltinHand().spec;
  const JointResult& j = r->joints[spec.SensorIndex("THJ5")];
  EXPECT_EQ(j.status, JointStatus::kFitFailed) << j.message;
  ASSERT_TRUE(j.loop_corrected);
  bool warned = false;
  for (const std::string& w : j.warnings) warned |= w.rfind("loop_corrected_manual", 0) == 0;
  EXPECT_TRUE(warned);
  // A joint whose fit ran carries no such warning.
  const JointResult& thj4 = r->joints[spec.SensorIndex("THJ4")];
  EXPECT_EQ(thj4.status, JointStatus::kOk);
  for (const std::string& w : thj4.warnings) EXPECT_NE(w.rfind("loop_corrected_manual", 0), 0u);
}

// Gross outliers of the kinds seen in the field, injected into the
// reference tracking session: one marker at 1e30 m for a second (it made
// Procrustes call the markers collinear and failed the job) and one joint's
// raw at 3e38 for a second (it bent the curve non-monotonic, reported ok).
// The engine drops both, says so, and calibrates as well as on clean data.
TEST(Calibrate, GrossOutliersAreDroppedAndNamed) {
  const SimulatedRun& run = Reference();
  ASSERT_TRUE(run.result.ok()) << run.result.status();
  // The control: the clean sessions (with the simulator's one-sample ADC
  // spikes, the median prefilter's job) have none.
  for (const std::string& w : run.result->warnings) EXPECT_NE(w.rfind("gross_outlier", 0), 0u) << w;
  std::vector<SessionData> sessions = run.sessions;
  SessionData& s = sessions[0];
  const int marker = 3;
  for (int64_t f = 4800; f < 4800 + 480; ++f) {
    s.positions_m[(f * s.num_markers() + marker) * 3 + 1] = 1e30f;
    s.visible[f * s.num_markers() + marker] = 1;
  }
  int ffj3 = -1;
  for (int c = 0; c < s.num_joints(); ++c) ffj3 = s.joints[c] == "FFJ3" ? c : ffj3;
  ASSERT_GE(ffj3, 0);
  for (int64_t i = 20000; i < 21000; ++i) s.raw[i * s.num_joints() + ffj3] = 3e38;

  absl::StatusOr<CalibrationResult> r = Calibrate(testing::BuiltinHand(), sessions, Fast(), nullptr);
  ASSERT_TRUE(r.ok()) << r.status();
  const std::string marker_id = s.marker_ids[marker];
  bool named_marker = false, named_joint = false;
  for (const std::string& w : r->warnings) {
    std::printf("warning: %s\n", w.c_str());
    named_marker |= w.rfind("gross_outlier:", 0) == 0 &&
                    w.find("marker \"" + marker_id + "\": 480 of") != std::string::npos;
    named_joint |= w.rfind("gross_outlier:", 0) == 0 &&
                   w.find("joint \"FFJ3\": 1000 of") != std::string::npos;
  }
  EXPECT_TRUE(named_marker);
  EXPECT_TRUE(named_joint);
  const RobotSpec& spec = testing::BuiltinHand().spec;
  double worst_extra = 0;
  for (size_t k = 0; k < r->joints.size(); ++k) {
    const JointResult& j = r->joints[k];
    EXPECT_EQ(j.status, JointStatus::kOk) << j.joint << ": " << j.message;
    const double clean = ErrorVsTruthDeg(run.sim.truth.sensors[k], run.result->calibration[k]);
    const double dirty = ErrorVsTruthDeg(run.sim.truth.sensors[k], r->calibration[k]);
    worst_extra = std::max(worst_extra, dirty - clean);
    if (j.joint == "FFJ3") std::printf("FFJ3: %.3f deg clean, %.3f deg with outliers\n", clean, dirty);
  }
  std::printf("worst extra error vs clean: %.3f deg\n", worst_extra);
  EXPECT_LT(worst_extra, 0.1);
  const JointResult& j = r->joints[spec.SensorIndex("FFJ3")];
  EXPECT_LT(j.raw_max, 1e5) << "the 3e38 run reached the fit";
}

TEST(Calibrate, ProgressCanCancel) {
  const SimulatedRun& run = Reference();
  std::vector<Stage> stages;
  absl::StatusOr<CalibrationResult> r = Calibrate(
      testing::BuiltinHand(), {Truncated(run.sessions[0], 4800)}, Fast(), [&](Stage stage, double) {
        if (stages.empty() || stages.back() != stage) stages.push_back(stage);
        return stage != Stage::kPoses;
      });
  EXPECT_EQ(r.status().code(), absl::StatusCode::kCancelled) << r.status();
  EXPECT_EQ(r.status().message(), "calibration cancelled during poses");
  // Every stage reports from its start, in order, up to the cancelled one.
  EXPECT_THAT(stages,
              ::testing::ElementsAre(Stage::kTimeAlignment, Stage::kAlignment, Stage::kPoses));
}

TEST(Calibrate, InvalidOptionsNameTheField) {
  CalibrationOptions o;
  o.tracking.marker_noise_m = -1;
  absl::Status s = o.Validate();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("tracking.marker_noise_m = -1"), std::string::npos) << s;
}

}  // namespace
}  // namespace calib::pipeline
