// Is the per-joint uncertainty honest? (issue 12, point 5.)
//
// Workload: --seeds simulated sessions of the built-in hand (seeds 1..N,
// simulator defaults but a --minutes tracking session; four 60 s loop
// sessions), each calibrated with the default options on one thread. For
// each (seed, fitted joint) it compares the true RMS error of the final curve
// over the joint's range (testing::CurveErrorVsTruthDeg, engine_bench's "new"
// column) with the RMS of the joint's 1-sigma band (JointResult::sigma_rms_deg):
//   z = true RMS error / band RMS.
// The band is honest when z <= 2 ("the true error lies within the 2-sigma
// band") for 90-98% of the (seed, joint): a zero error e ~ N(0, s^2) gives
// P(|e| <= 2 s) = 95.4%. Prints per joint the median and max of z and its
// coverage, then the overall coverage, and the same for the zero
// (|mean signed error| / zero_sigma_deg).
//
//   build/bench/uncertainty_bench [--seeds 20] [--minutes 2] [--first-seed 1]
//       [--blocks 10]   (UncertaintyOptions::blocks, for ablations)
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "calib/pipeline/calibrate.h"
#include "calib/sim/simulator.h"
#include "calib/testing/builtin_hand.h"
#include "calib/testing/simulated_session.h"
#include "calib/testing/truth_error.h"

namespace {

double Median(std::vector<double> v) {
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

double Share(const std::vector<double>& z, double limit) {
  if (z.empty()) return NAN;
  return static_cast<double>(std::count_if(z.begin(), z.end(), [&](double v) { return v <= limit; })) /
         z.size();
}

}  // namespace

int main(int argc, char** argv) {
  int seeds = 20;
  uint64_t first_seed = 1;
  double minutes = 2;
  calib::pipeline::CalibrationOptions options;
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--seeds") && i + 1 < argc)
      seeds = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--first-seed") && i + 1 < argc)
      first_seed = std::strtoull(argv[++i], nullptr, 10);
    else if (!std::strcmp(argv[i], "--minutes") && i + 1 < argc)
      minutes = std::atof(argv[++i]);
    else if (!std::strcmp(argv[i], "--blocks") && i + 1 < argc)
      options.uncertainty.blocks = std::atoi(argv[++i]);
    else {
      std::fprintf(stderr, "usage: %s [--seeds 20] [--minutes 2] [--first-seed 1] [--blocks 10]\n", argv[0]);
      return 2;
    }
  }
  const calib::ComposedModel& hand = calib::testing::BuiltinHand();
  std::printf(
      "workload: %d seeds (%llu..%llu), %.1f-minute tracking session at 480 Hz + 4 loop sessions "
      "of 60 s each, default options, one thread\n",
      seeds, static_cast<unsigned long long>(first_seed),
      static_cast<unsigned long long>(first_seed + seeds - 1), minutes);
  std::vector<std::string> names;
  std::vector<std::vector<double>> z_curve, z_zero;  // per joint, over seeds
  // The sensor fit of the noise-free true curve itself (uniform in angle),
  // RMS error against it, per joint over seeds: for the Hall joints not the
  // rational family's floor but the fit's shortfall from it (uncertainty.h).
  std::vector<std::vector<double>> floor_deg;
  int unavailable = 0;
  int mismatches = 0;  // seeds whose clean hand raised model_mismatch
  const auto start = std::chrono::steady_clock::now();
  for (int s = 0; s < seeds; ++s) {
    calib::sim::SimulatorOptions so;
    so.seed = first_seed + s;
    so.motion.duration_s = 60 * minutes;
    absl::StatusOr<calib::sim::Simulation> sim = calib::sim::Simulate(hand, so);
    if (!sim.ok()) {
      std::fprintf(stderr, "simulate: %s\n", sim.status().ToString().c_str());
      return 1;
    }
    absl::StatusOr<calib::pipeline::CalibrationResult> r = calib::pipeline::Calibrate(
        hand, calib::testing::SessionsFromSimulation(*sim), options, nullptr);
    if (!r.ok()) {
      std::fprintf(stderr, "calibrate seed %llu: %s\n",
                   static_cast<unsigned long long>(so.seed), r.status().ToString().c_str());
      return 1;
    }
    if (names.empty()) {
      for (const auto& j : r->joints) names.push_back(j.joint);
      z_curve.resize(names.size());
      z_zero.resize(names.size());
      floor_deg.resize(names.size());
    }
    // The clean hand must not look mismatched (model_consistency.h).
    mismatches += r->tracking.consistency.mismatch ? 1 : 0;
    std::printf("seed %llu%s:", static_cast<unsigned long long>(so.seed),
                r->tracking.consistency.mismatch ? " (model_mismatch raised)" : "");
    for (size_t k = 0; k < r->joints.size(); ++k) {
      const auto& j = r->joints[k];
      if (!j.fitted) continue;
      if (j.sigma_band.empty()) {
        ++unavailable;
        continue;
      }
      double mean = 0;
      const double rms =
          calib::testing::CurveErrorVsTruthDeg(sim->truth.sensors[k], r->calibration[k], &mean);
      z_curve[k].push_back(rms / j.sigma_rms_deg);
      {
        const calib::sim::TrueSensor& t = sim->truth.sensors[k];
        std::vector<double> raw, angle;
        for (int i = 0; i < 2000; ++i) {
          angle.push_back(t.range().lower_rad +
                          (t.range().upper_rad - t.range().lower_rad) * i / 1999);
          raw.push_back(t.RawFromAngle(angle.back()));
        }
        absl::StatusOr<calib::fit::SensorFit> f = calib::fit::FitSensor(
            j.kind, raw, angle, {t.range().lower_rad, t.range().upper_rad}, {}, nullptr);
        floor_deg[k].push_back(f.ok() ? calib::testing::CurveErrorVsTruthDeg(t, *f) : NAN);
      }
      z_zero[k].push_back(std::abs(mean) / j.zero_sigma_deg);
      std::printf(" %s %.3f/%.3f", j.joint.c_str(), rms, j.sigma_rms_deg);
    }
    std::printf("\n");
    std::fflush(stdout);
  }
  std::printf("\n%-5s %6s %9s %9s %9s %9s %9s\n", "joint", "n", "med_z", "max_z", "cover2", "zero2",
              "floor");
  std::vector<double> all_curve, all_zero;
  for (size_t k = 0; k < names.size(); ++k) {
    std::printf("%-5s %6zu %9.2f %9.2f %9.2f %9.2f %9.3f\n", names[k].c_str(), z_curve[k].size(),
                Median(z_curve[k]),
                z_curve[k].empty() ? NAN : *std::max_element(z_curve[k].begin(), z_curve[k].end()),
                Share(z_curve[k], 2), Share(z_zero[k], 2), Median(floor_deg[k]));
    all_curve.insert(all_curve.end(), z_curve[k].begin(), z_curve[k].end());
    all_zero.insert(all_zero.end(), z_zero[k].begin(), z_zero[k].end());
  }
  std::printf("(z = true RMS error over the joint's range / RMS of its 1-sigma band; cover2 = "
              "share with z <= 2; zero2 = share with |mean error| <= 2 zero sigma; floor = median RMS error, deg, of "
              "the sensor fit of the noise-free true curve)\n");
  std::printf("coverage: %.1f%% of %zu (seed, joint) within 2 sigma (target 90-98%%); within 1 "
              "sigma %.1f%%; median z %.2f; zero within 2 sigma %.1f%%; band unavailable %d\n",
              100 * Share(all_curve, 2), all_curve.size(), 100 * Share(all_curve, 1),
              Median(all_curve), 100 * Share(all_zero, 2), unavailable);
  std::printf("model_mismatch raised on %d of %d clean seeds (each would run identification)\n",
              mismatches, seeds);
  std::printf("wall %.0f s\n", std::chrono::duration<double>(std::chrono::steady_clock::now() -
                                                             start).count());
  return 0;
}
