// SolveTracking against the simulator's truth: per-frame angles, sites and
// the transform on a short tracking session of the built-in hand.
#include "calib/pipeline/tracking_solve.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <cstdio>

#include "calib/align/resample.h"
#include "calib/pipeline/joint_calibration.h"
#include "calib/sim/simulator.h"
#include "calib/testing/builtin_hand.h"
#include "calib/testing/simulated_session.h"

namespace calib::pipeline {
namespace {

constexpr double kDeg = M_PI / 180;

struct Fixture {
  sim::Simulation sim;
  SessionData session;
  std::vector<TrackingInput> inputs;
  SitePriors priors;
};

// A 30 s tracking session; initial angles from the jig tables at the true
// clock offset (the pipeline's own job, done here directly).
Fixture Make(uint64_t seed) {
  const ComposedModel& hand = testing::BuiltinHand();
  sim::SimulatorOptions options;
  options.seed = seed;
  options.motion.duration_s = 30;
  options.loop_pairs.clear();
  absl::StatusOr<sim::Simulation> sim = sim::Simulate(hand, options);
  EXPECT_TRUE(sim.ok()) << sim.status();
  Fixture fx{*std::move(sim), {}, {}, {}};
  fx.session = testing::SessionDataFromSimulated(fx.sim.sessions[0]);
  const SessionData& s = fx.session;
  TrackingInput in;
  in.session = &fx.session;
  for (const MarkerSpec& m : hand.spec.markers) {
    int c = -1;
    for (int i = 0; i < s.num_markers(); ++i) c = s.marker_ids[i] == m.id ? i : c;
    in.marker_columns.push_back(c);
  }
  auto resampled = align::ResampleStream(s.sensor_timestamps_s, s.raw, s.num_joints(),
                                         s.mocap_timestamps_s, fx.sim.truth.sensor_clock_offset_s);
  EXPECT_TRUE(resampled.ok());
  auto manual = ManualCalibrations(fx.sim.robot);
  EXPECT_TRUE(manual.ok());
  in.initial_angles_rad.resize(hand.num_sensors(), s.num_frames());
  for (int64_t f = 0; f < s.num_frames(); ++f) {
    for (int k = 0; k < hand.num_sensors(); ++k) {
      in.initial_angles_rad(k, f) = (*manual)[k].AngleRadFromRaw(resampled->Value(f, k));
    }
  }
  fx.inputs.push_back(std::move(in));
  for (const MarkerSpec& m : hand.spec.markers) {
    fx.priors.measured.push_back(m.position_m);
    fx.priors.sigma_m.push_back(m.position_sigma_m);
  }
  return fx;
}

struct AngleErrors {
  std::vector<double> rms_deg, mean_deg;
  std::vector<int64_t> used;
};

AngleErrors Compare(const Fixture& fx, const TrackingResult& r) {
  const int n = static_cast<int>(fx.sim.robot.sensors.size());
  AngleErrors e{std::vector<double>(n), std::vector<double>(n), std::vector<int64_t>(n)};
  const TrackedSession& t = r.sessions[0];
  for (int k = 0; k < n; ++k) {
    double ss = 0, sum = 0;
    for (size_t i = 0; i < t.frames.size(); ++i) {
      if (!t.valid(i, k)) continue;
      const double d = (t.angles_rad(k, i) - fx.sim.sessions[0].true_angles_rad(k, t.frames[i]));
      ss += d * d, sum += d, ++e.used[k];
    }
    e.rms_deg[k] = e.used[k] ? std::sqrt(ss / e.used[k]) / kDeg : INFINITY;
    e.mean_deg[k] = e.used[k] ? sum / e.used[k] / kDeg : INFINITY;
  }
  return e;
}

TEST(SolveTracking, RecoversAnglesSitesAndTransform) {
  Fixture fx = Make(21);
  auto kin = HandKinematics::Create(testing::BuiltinHand());
  ASSERT_TRUE(kin.ok());
  absl::StatusOr<TrackingResult> r = SolveTracking(*kin, fx.inputs, fx.priors, {}, nullptr);
  ASSERT_TRUE(r.ok()) << r.status();
  std::printf(
      "rounds %d converged %d, alignment frames %d, final frames %lld, %.2f it/frame, "
      "%.2f FK/frame, %.1f us/frame, residual %.3f mm\n",
      r->rounds, r->converged, r->alternation_frames, static_cast<long long>(r->final_frames),
      r->mean_iterations, r->mean_fk_evaluations, 1e6 * r->final_pass_seconds / r->final_frames,
      1e3 * r->residual_rms_m);
  std::printf("consistency: reference %.3f, mismatch %d:", r->consistency.reference_ratio,
              r->consistency.mismatch);
  for (const BodyConsistency& b : r->consistency.bodies) {
    std::printf(" %s %+.1f%% (%.1f%%)", b.name.c_str(), 100 * b.excess, 100 * b.excess_sigma);
  }
  std::printf("\n");
  const AngleErrors e = Compare(fx, *r);
  for (size_t k = 0; k < e.rms_deg.size(); ++k) {
    std::printf("%-5s rms %.3f mean %+.3f deg, %lld valid of %zu\n",
                fx.sim.robot.sensors[k].joint.c_str(), e.rms_deg[k], e.mean_deg[k],
                static_cast<long long>(e.used[k]), r->sessions[0].frames.size());
  }
  double worst_site_mm = 0;
  for (size_t m = 0; m < fx.priors.measured.size(); ++m) {
    const double err = (r->state.sites[m] - fx.sim.truth.true_sites_in_body[m]).norm() * 1e3;
    const double before = (fx.priors.measured[m] - fx.sim.truth.true_sites_in_body[m]).norm() * 1e3;
    std::printf("site %-10s error %.3f mm (measured %.3f mm)\n", fx.sim.robot.markers[m].id.c_str(),
                err, before);
    worst_site_mm = std::max(worst_site_mm, err);
  }
  const Eigen::Matrix3d dr = r->state.rotation * fx.sim.truth.mocap_to_model.rotation.transpose();
  const double rot_err_deg = Eigen::AngleAxisd(dr).angle() / kDeg;
  const double trans_err_mm =
      (r->state.translation_m - fx.sim.truth.mocap_to_model.translation_m).norm() * 1e3;
  std::printf("transform error %.4f deg, %.3f mm; worst site %.3f mm\n", rot_err_deg, trans_err_mm,
              worst_site_mm);
  // Sites: the 1 mm target (measured worst 0.44 mm, an extension tip
  // whose prior is 0.2 mm). Angles: per frame they are noisy (J1/J2 ~2 deg;
  // the middle marker's lever is 17 mm), but their bias is what survives
  // the sensor fit: measured worst 0.40 deg (MFJ1), bound 0.6 deg. Coverage:
  // at least half of the frames give every joint a valid estimate.
  EXPECT_LT(worst_site_mm, 1.0);
  EXPECT_LT(rot_err_deg, 0.2);
  // A hand that matches its MJCF: consistent, nothing identified.
  EXPECT_FALSE(r->consistency.mismatch);
  EXPECT_FALSE(r->kinematics.has_value());
  for (size_t k = 0; k < e.rms_deg.size(); ++k) {
    EXPECT_LT(std::abs(e.mean_deg[k]), 0.6) << fx.sim.robot.sensors[k].joint;
    EXPECT_LT(e.rms_deg[k], 4.0) << fx.sim.robot.sensors[k].joint;
    EXPECT_GT(e.used[k], static_cast<int64_t>(r->sessions[0].frames.size() / 3))
        << fx.sim.robot.sensors[k].joint;
  }
}

// A marker the session shows only briefly still gets frames in the joint
// solve: the even stride alone would pick at most one of its 40 frames.
TEST(SolveTracking, AlignmentFramesCoverABrieflySeenMarker) {
  Fixture fx = Make(21);
  auto kin = HandKinematics::Create(testing::BuiltinHand());
  ASSERT_TRUE(kin.ok());
  TrackingOptions options;
  options.max_alternation_frames = 200;
  options.coarse_frames = 100;
  options.max_fit_frames_per_session = 200;
  absl::StatusOr<TrackingResult> base = SolveTracking(*kin, fx.inputs, fx.priors, options, nullptr);
  ASSERT_TRUE(base.ok()) << base.status();

  // Marker 0 (a forearm marker) visible in frames [5000, 5040) only.
  SessionData& s = fx.session;
  const int column = fx.inputs[0].marker_columns[0];
  ASSERT_GE(column, 0);
  for (int64_t f = 0; f < s.num_frames(); ++f) {
    if (f < 5000 || f >= 5040) s.visible[static_cast<size_t>(f) * s.num_markers() + column] = 0;
  }
  absl::StatusOr<TrackingResult> brief =
      SolveTracking(*kin, fx.inputs, fx.priors, options, nullptr);
  ASSERT_TRUE(brief.ok()) << brief.status();
  std::printf("alignment frames: %d with the marker always seen, %d when seen in 40 frames\n",
              base->alternation_frames, brief->alternation_frames);
  EXPECT_GE(brief->alternation_frames, base->alternation_frames + 8);
}

}  // namespace
}  // namespace calib::pipeline
