// The calibration engine's accuracy and speed benchmark (issue 4).
//
// Workload: the simulator's defaults (the 10-minute reference tracking
// session at 480 Hz, four 60 s loop-closure sessions) on the built-in hand,
// calibrated on one thread. Prints, per joint, the RMS error over the
// joint's range of the manual and the new calibration against the true
// curve; the clock offset, site and transform errors; the paper's two claims
// as ablations (the same session without extensions, i.e. the tip marker on
// the distal link itself; and the thumb without loop closure); and the time
// per stage beside the cost of MuJoCo's forward kinematics on this machine,
// with the ratio of the whole calibration to one FK per mocap frame of the
// sessions. --threads is the engine's thread budget (default 2, the
// server's default core budget); its CPU seconds show how much of it it used.
//
//   build/bench/engine_bench [--seed 7] [--minutes 10] [--threads 2] [--no-ablations]
//       [--keep-s S] [--chunk-s C] [--model-error] [--identify off|auto|always]
//       [--tolerance DEG MM]
// --keep-s S gives the engine only what a calibration job loads of each
// session (pipeline::KeepWindows with max_kept_s = S; default here 0: the
// whole session), in chunks of C s (default the job's). --model-error
// simulates a true hand off the MJCF by the reference sizes
// (calib::sim::ModelErrorOptions::Reference()); the engine gets the MJCF.
#include <mujoco/mujoco.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "absl/strings/str_format.h"
#include "bench/bench_timing.h"
#include "calib/compose.h"
#include "calib/pipeline/calibrate.h"
#include "calib/robot_spec_proto.h"
#include "calib/sim/simulator.h"
#include "calib/testing/builtin_hand.h"
#include "calib/testing/kinematic_truth.h"
#include "calib/testing/simulated_session.h"
#include "calib/testing/truth_error.h"
#include "calib/thread_budget.h"

namespace {

using calib::pipeline::CalibrationResult;
using calib::pipeline::JointCalibration;
constexpr double kDeg = M_PI / 180;
calib::sim::ModelErrorOptions model_error;  // --model-error: the reference sizes
using calib::pipeline::KinematicIdentification;
KinematicIdentification identification = KinematicIdentification::kAuto;  // --identify
double tolerance_deg = 0, tolerance_mm = 0;  // --tolerance DEG MM: the model tolerance
int id_frames = 0;    // --id-frames: TrackingOptions::identification_frames (0: default)
double id_ratio = 0;  // --id-ratio: IdentifiabilityOptions::min_information_ratio (0: default)
int refine_frames = 0;  // --refine-frames: CalibrationOptions::max_refine_frames (0: default)

bool ParseIdentification(const char* text, KinematicIdentification* out) {
  if (!std::strcmp(text, "off")) return *out = KinematicIdentification::kOff, true;
  if (!std::strcmp(text, "auto")) return *out = KinematicIdentification::kAuto, true;
  if (!std::strcmp(text, "always")) return *out = KinematicIdentification::kAlways, true;
  return false;
}

const char* IdentificationName(KinematicIdentification i) {
  return i == KinematicIdentification::kOff    ? "off"
         : i == KinematicIdentification::kAuto ? "auto"
                                               : "always";
}

void PrintConsistency(const char* label, const calib::pipeline::ModelConsistency& c) {
  std::printf("%s: reference chi2/dof %.3f (%s); mismatch %d\n  ", label, c.reference_ratio,
              c.reference_from_markers ? "forearm markers" : "stated noise", c.mismatch);
  for (const auto& b : c.bodies) {
    std::printf(" %s %.3f (%+.1f%% +- %.1f%%)%s", b.name.c_str(), b.ratio, 100 * b.excess,
                100 * b.excess_sigma, b.mismatch ? " MISMATCH" : "");
  }
  std::printf("\n");
}

// Identified corrections against the simulator's (equivalent) truth.
void PrintIdentification(const calib::ComposedModel& hand, const calib::pipeline::TrackingResult& t,
                         const calib::sim::Simulation& sim) {
  if (!t.kinematics.has_value()) {
    std::printf("kinematic identification: not run\n");
    return;
  }
  const calib::pipeline::KinematicEstimate& k = *t.kinematics;
  const Eigen::VectorXd truth = calib::testing::TrueKinematicValues(hand, k.params, sim.truth.model_error);
  int identified = 0;
  double worst_tilt = 0, worst_shift = 0, rms_tilt = 0, rms_shift = 0;
  int tilts = 0, shifts = 0;
  for (size_t i = 0; i < k.params.size(); ++i) {
    const bool tilt = k.params[i].kind == calib::pipeline::KinematicParameterKind::kAxisTilt;
    const double e = std::abs(k.values[i] - truth[i]) * (tilt ? 1 / kDeg : 1e3);
    if (!k.analysis.identified[i]) continue;
    ++identified;
    (tilt ? worst_tilt : worst_shift) = std::max(tilt ? worst_tilt : worst_shift, e);
    (tilt ? rms_tilt : rms_shift) += e * e;
    ++(tilt ? tilts : shifts);
  }
  std::printf(
      "kinematic identification: %zu parameters, rank %d identified combinations, %d parameters "
      "identified on their own; those vs truth: tilts worst %.3f rms %.3f deg (%d), shifts worst "
      "%.3f rms %.3f mm (%d)\n",
      k.params.size(), k.analysis.identified_rank, identified, worst_tilt,
      tilts ? std::sqrt(rms_tilt / tilts) : 0.0, tilts, worst_shift,
      shifts ? std::sqrt(rms_shift / shifts) : 0.0, shifts);
  double all_tilt = 0, all_shift = 0;
  for (size_t i = 0; i < k.params.size(); ++i) {
    const bool tilt = k.params[i].kind == calib::pipeline::KinematicParameterKind::kAxisTilt;
    const double unit = tilt ? 1 / kDeg : 1e3;
    (tilt ? all_tilt : all_shift) += std::pow((k.values[i] - truth[i]) * unit, 2);
  }
  if (std::getenv("CALIB_BENCH_VERBOSE") != nullptr) {
    for (size_t i = 0; i < k.params.size(); ++i) {
      const bool tilt = k.params[i].kind == calib::pipeline::KinematicParameterKind::kAxisTilt;
      const double unit = tilt ? 1 / kDeg : 1e3;
      std::printf("  %-20s est %7.3f raw %7.3f true %7.3f post %6.3f data %8.3f %s\n",
                  calib::pipeline::KinematicParameterName(hand, k.params[i]).c_str(),
                  k.values[i] * unit, k.unprojected_values[i] * unit, truth[i] * unit,
                  k.analysis.posterior_sigma[i] * unit, k.analysis.data_sigma[i] * unit,
                  k.analysis.identified[i] ? "ID" : "");
    }
  }
  std::printf("  all parameters vs truth: tilt rms %.3f deg, shift rms %.3f mm\n",
              std::sqrt(all_tilt / (k.params.size() / 2)), std::sqrt(all_shift / (k.params.size() / 2)));
}

using calib::bench::CpuSeconds;
using calib::bench::Seconds;

double ErrorVsTruthDeg(const calib::sim::TrueSensor& s, const JointCalibration& c,
                       double* mean_deg = nullptr) {
  return calib::testing::CurveErrorVsTruthDeg(s, c, mean_deg);
}

struct Outcome {
  calib::sim::Simulation sim;
  CalibrationResult result;
  std::vector<double> manual_deg, new_deg, new_mean_deg;
  double simulate_s = 0, calibrate_s = 0, calibrate_cpu_s = 0;
  int64_t mocap_frames = 0;  // all sessions
};

Outcome RunOne(const calib::ComposedModel& hand, uint64_t seed, double minutes,
               const calib::pipeline::CalibrationOptions& options, double keep_s,
               double chunk_s) {
  Outcome o;
  calib::ThreadBudget::Lease base;
  if (options.threads != nullptr) base = options.threads->Acquire();
  calib::sim::SimulatorOptions so;
  so.seed = seed;
  so.motion.duration_s = 60 * minutes;
  so.model_error = model_error;
  auto t0 = std::chrono::steady_clock::now();
  absl::StatusOr<calib::sim::Simulation> sim = calib::sim::Simulate(hand, so);
  if (!sim.ok()) {
    std::fprintf(stderr, "simulate: %s\n", sim.status().ToString().c_str());
    std::exit(1);
  }
  o.simulate_s = Seconds(t0);
  o.sim = *std::move(sim);
  std::vector<calib::pipeline::SessionData> sessions =
      calib::testing::SessionsFromSimulation(o.sim);
  for (const auto& s : sessions) o.mocap_frames += s.num_frames();  // as recorded
  if (keep_s > 0) {
    calib::pipeline::SessionWindowOptions wo;
    wo.max_kept_s = keep_s;
    if (chunk_s > 0) wo.chunk_s = chunk_s;
    for (calib::pipeline::SessionData& s : sessions) {
      // As the job's loader: the frame stride for tracking sessions only.
      wo.max_frames = s.kind == calib::pipeline::SessionKind::kTracking
                          ? options.tracking.max_fit_frames_per_session
                          : 0;
      const calib::pipeline::SessionWindows w = calib::pipeline::SessionWindows::Plan(
          s.mocap_timestamps_s.front(), s.mocap_timestamps_s.back(), wo, s.num_frames());
      s = calib::pipeline::KeepWindows(s, w);
    }
  }
  t0 = std::chrono::steady_clock::now();
  const double cpu0 = CpuSeconds();
  absl::StatusOr<CalibrationResult> r =
      calib::pipeline::Calibrate(hand, sessions, options, nullptr);
  o.calibrate_s = Seconds(t0);
  o.calibrate_cpu_s = CpuSeconds() - cpu0;
  if (!r.ok()) {
    std::fprintf(stderr, "calibrate: %s\n", r.status().ToString().c_str());
    std::exit(1);
  }
  o.result = *std::move(r);
  auto manual = calib::pipeline::ManualCalibrations(o.sim.robot);
  for (size_t k = 0; k < o.result.calibration.size(); ++k) {
    o.manual_deg.push_back(ErrorVsTruthDeg(o.sim.truth.sensors[k], (*manual)[k]));
    double mean = 0;
    o.new_deg.push_back(ErrorVsTruthDeg(o.sim.truth.sensors[k], o.result.calibration[k], &mean));
    o.new_mean_deg.push_back(mean);
  }
  return o;
}

// The built-in hand with each extension removed and its marker on the
// distal link where the rod would start (hand-placed, 2 mm prior).
calib::ComposedModel WithoutExtensions() {
  const std::string dir = calib::testing::ModelsDir() + "/shadow_hand/";
  absl::StatusOr<calib::RobotSpec> spec = calib::RobotSpecFromJsonFile(dir + "robot.json");
  if (!spec.ok()) std::exit(1);
  for (calib::MarkerSpec& m : spec->markers) {
    if (m.extension.empty()) continue;
    const calib::ExtensionSpec& e = spec->extensions[spec->ExtensionIndex(m.extension)];
    m.body = e.body;
    m.position_m = e.base_m;
    m.position_sigma_m = 0.002;
    m.extension.clear();
  }
  spec->extensions.clear();
  absl::StatusOr<calib::ComposedModel> c = calib::ComposeModelFromFile(dir + "hand.xml", *spec, {});
  if (!c.ok()) {
    std::fprintf(stderr, "compose: %s\n", c.status().ToString().c_str());
    std::exit(1);
  }
  return *std::move(c);
}

bool IsThumbBase(const std::string& j) { return j == "THJ5" || j == "THJ4"; }
bool IsDistal(const std::string& j) {
  return j.size() == 4 && (j[3] == '1' || j[3] == '2') && j[0] != 'W';
}

}  // namespace

int main(int argc, char** argv) {
  uint64_t seed = 7;
  double minutes = 10;
  bool ablations = true;
  int threads = 2;
  double keep_s = 0, chunk_s = 0;
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--seed") && i + 1 < argc)
      seed = std::strtoull(argv[++i], nullptr, 10);
    else if (!std::strcmp(argv[i], "--minutes") && i + 1 < argc)
      minutes = std::atof(argv[++i]);
    else if (!std::strcmp(argv[i], "--no-ablations"))
      ablations = false;
    else if (!std::strcmp(argv[i], "--threads") && i + 1 < argc && std::atoi(argv[i + 1]) >= 1)
      threads = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--keep-s") && i + 1 < argc)
      keep_s = std::atof(argv[++i]);
    else if (!std::strcmp(argv[i], "--chunk-s") && i + 1 < argc)
      chunk_s = std::atof(argv[++i]);
    else if (!std::strcmp(argv[i], "--identify") && i + 1 < argc &&
             ParseIdentification(argv[i + 1], &identification))
      ++i;
    else if (!std::strcmp(argv[i], "--tolerance") && i + 2 < argc) {
      tolerance_deg = std::atof(argv[++i]);
      tolerance_mm = std::atof(argv[++i]);
    } else if (!std::strcmp(argv[i], "--id-frames") && i + 1 < argc)
      id_frames = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--id-ratio") && i + 1 < argc)
      id_ratio = std::atof(argv[++i]);
    else if (!std::strcmp(argv[i], "--refine-frames") && i + 1 < argc)
      refine_frames = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--model-error"))
      model_error = calib::sim::ModelErrorOptions::Reference();
    else {
      std::fprintf(stderr,
                   "usage: %s [--seed N] [--minutes M] [--threads N] [--no-ablations] [--keep-s S] "
                   "[--chunk-s C] [--model-error] [--identify off|auto|always] [--tolerance DEG MM] "
                   "[--id-frames N] [--id-ratio R] [--refine-frames N]\n",
                   argv[0]);
      return 2;
    }
  }
  const calib::ComposedModel& hand = calib::testing::BuiltinHand();
  calib::ThreadBudget budget(threads);
  calib::pipeline::CalibrationOptions options;
  options.threads = &budget;
  options.tracking.identification = identification;
  if (id_ratio > 0) options.tracking.identifiability.min_information_ratio = id_ratio;
  if (id_frames > 0) options.tracking.identification_frames = id_frames;
  if (refine_frames > 0) options.max_refine_frames = refine_frames;
  if (tolerance_deg > 0) options.tracking.model_tolerance.axis_tilt_sigma_rad = tolerance_deg * kDeg;
  if (tolerance_mm > 0) options.tracking.model_tolerance.axis_position_sigma_m = 1e-3 * tolerance_mm;

  // The FK floor: mj_kinematics on the composed hand.
  const double fk_s = calib::bench::MeasureFkFloorSeconds(hand);

  std::printf(
      "workload: seed %llu, %.0f-minute tracking session at 480 Hz + 4 loop sessions of 60 s; "
      "engine given %s; %s\n",
      static_cast<unsigned long long>(seed), minutes,
      keep_s > 0 ? absl::StrFormat("%g s of each (chunks, as a job loads)", keep_s).c_str()
                 : "whole sessions",
      model_error.any()
          ? absl::StrFormat("model error: bodies %g mm, axes %g deg per component, anchors %g mm, "
                            "fingertips %g mm",
                            1e3 * model_error.body_position_sigma_m,
                            model_error.axis_tilt_sigma_rad / kDeg,
                            1e3 * model_error.joint_position_sigma_m,
                            1e3 * model_error.fingertip_position_sigma_m)
                .c_str()
          : "no model error");
  Outcome main = RunOne(hand, seed, minutes, options, keep_s, chunk_s);
  const CalibrationResult& r = main.result;
  std::printf("simulate %.1f s, calibrate %.2f s wall, %.2f s CPU (%.2f of %d threads)\n",
              main.simulate_s, main.calibrate_s, main.calibrate_cpu_s,
              main.calibrate_cpu_s / main.calibrate_s, threads);
  std::printf("calibrate / (one FK per mocap frame: %lld frames x %.2f us = %.2f s) = %.1fx\n",
              static_cast<long long>(main.mocap_frames), 1e6 * fk_s, main.mocap_frames * fk_s,
              main.calibrate_s / (main.mocap_frames * fk_s));
  for (const auto& t : r.stage_times)
    std::printf("  %-14s %6.2f s\n", calib::pipeline::StageName(t.stage).data(), t.seconds);
  std::printf(
      "alignment: %d frames, %d iterations (converged %d); final pass %lld frames, %.2f "
      "LM iterations and %.2f FK per frame, %.1f us per frame (all digits at once)\n",
      r.tracking.alternation_frames, r.tracking.rounds, r.tracking.converged,
      static_cast<long long>(r.tracking.final_frames), r.tracking.mean_iterations,
      r.tracking.mean_fk_evaluations,
      1e6 * r.tracking.final_pass_seconds / std::max<int64_t>(r.tracking.final_frames, 1));
  std::printf("refinement: %d frames, %d iterations\n", r.refinement_frames,
              r.refinement_iterations);
  // How the joint solve converged: the objective after each accepted step,
  // relative to the final one (chi-square units above it).
  if (!r.tracking.cost_history.empty()) {
    const double final_cost = r.tracking.cost_history.back();
    std::printf("alignment cost above final (chi2 units) per accepted step:");
    for (double c : r.tracking.cost_history) std::printf(" %.3g", c - final_cost);
    std::printf("\n");
  }

  Outcome no_loop;
  Outcome no_ext;
  if (ablations) {
    calib::pipeline::CalibrationOptions nl = options;
    nl.use_loop_closure = false;
    no_loop = RunOne(hand, seed, minutes, nl, keep_s, chunk_s);
    static const calib::ComposedModel bare = WithoutExtensions();
    no_ext = RunOne(bare, seed, minutes, options, keep_s, chunk_s);
  }

  std::printf("\n%-5s %-4s %9s %9s %9s %9s %9s %9s %8s %6s\n", "joint", "kind", "manual", "new",
              "new_mean", ablations ? "no_loop" : "-", ablations ? "no_ext" : "-", "resid",
              "samples", "cover");
  double worst_finger = 0, worst_ratio_thumb = 1e9;
  std::vector<double> distal_ratio;
  for (size_t k = 0; k < r.joints.size(); ++k) {
    const auto& j = r.joints[k];
    std::printf("%-5s %-4s %9.3f %9.3f %+9.3f %9.3f %9.3f %9.3f %8d %6.2f %6.2fs %4d %s\n",
                j.joint.c_str(), j.kind == calib::SensorKind::kHall ? "hall" : "pot",
                main.manual_deg[k], main.new_deg[k], main.new_mean_deg[k],
                ablations ? no_loop.new_deg[k] : NAN, ablations ? no_ext.new_deg[k] : NAN,
                j.residual_rms_deg, j.num_samples, j.covered_range_fraction, j.fit_seconds,
                j.fit_iterations, calib::pipeline::JointStatusName(j.status).data());
    if (j.joint.rfind("TH", 0) != 0 && j.joint.rfind("WR", 0) != 0) {
      worst_finger = std::max(worst_finger, main.new_deg[k]);
    }
    if (IsThumbBase(j.joint))
      worst_ratio_thumb = std::min(worst_ratio_thumb, main.manual_deg[k] / main.new_deg[k]);
    if (ablations && IsDistal(j.joint)) distal_ratio.push_back(no_ext.new_deg[k] / main.new_deg[k]);
  }
  std::printf("(deg RMS over each joint's range against the true curve)\n");
  std::printf(
      "worst finger joint %.3f deg (target 0.25); thumb base manual/new at least %.1fx (target "
      "5x)\n",
      worst_finger, worst_ratio_thumb);
  if (!distal_ratio.empty()) {
    std::sort(distal_ratio.begin(), distal_ratio.end());
    std::printf(
        "without extensions, J1/J2 error ratio (no_ext / ext): median %.1fx, min %.1fx, max "
        "%.1fx\n",
        distal_ratio[distal_ratio.size() / 2], distal_ratio.front(), distal_ratio.back());
  }
  double worst_site = 0, worst_off_forearm = 0;
  size_t worst_marker = 0;
  for (size_t m = 0; m < r.sites.size(); ++m) {
    const double e = (r.sites[m] - main.sim.truth.true_sites_in_body[m]).norm();
    if (e > worst_site) worst_site = e, worst_marker = m;
    if (main.sim.robot.markers[m].body != "forearm")
      worst_off_forearm = std::max(worst_off_forearm, e);
  }
  std::printf("sites: worst %s; off the forearm (whose sites share WRJ2's gauge) worst %.3f mm\n",
              main.sim.robot.markers[worst_marker].id.c_str(), 1e3 * worst_off_forearm);
  const Eigen::Matrix3d dr = r.rotation * main.sim.truth.mocap_to_model.rotation.transpose();
  std::printf("sites: worst %.3f mm from truth (target 1 mm); transform %.4f deg, %.3f mm\n",
              1e3 * worst_site, Eigen::AngleAxisd(dr).angle() / kDeg,
              1e3 * (r.translation_m - main.sim.truth.mocap_to_model.translation_m).norm());
  std::printf("clock offset: estimated %.3f ms, true %.3f ms, error %.3f ms (target 1 ms)\n",
              1e3 * r.clock_offset_s, 1e3 * main.sim.truth.sensor_clock_offset_s,
              1e3 * std::abs(r.clock_offset_s - main.sim.truth.sensor_clock_offset_s));
  std::printf("marker residual RMS %.3f mm\n", 1e3 * r.residual_rms_m);
  std::printf("identification: %s\n", IdentificationName(identification));
  PrintConsistency("nominal model consistency", r.tracking.consistency);
  if (r.tracking.corrected_consistency.has_value()) {
    PrintConsistency("corrected model consistency", *r.tracking.corrected_consistency);
  }
  PrintIdentification(hand, r.tracking, main.sim);
  for (const auto& v : r.loop_test) {
    std::printf(
        "loop test %-10s manual mean %.2f median %.2f p95 %.2f max %.2f mm | new mean %.2f "
        "median %.2f p95 %.2f max %.2f mm\n",
        v.session_id.c_str(), 1e3 * v.manual.mean_m, 1e3 * v.manual.median_m, 1e3 * v.manual.p95_m,
        1e3 * v.manual.max_m, 1e3 * v.calibrated.mean_m, 1e3 * v.calibrated.median_m,
        1e3 * v.calibrated.p95_m, 1e3 * v.calibrated.max_m);
    if (v.consistency.has_value()) {
      const auto& c = *v.consistency;
      std::printf("  contact residual rms %.3f mm: %.2fx the sensors' noise %.3f mm (with the "
                  "curves' uncertainty %.3f mm)%s\n",
                  1e3 * c.rms_m, c.noise_ratio, 1e3 * c.noise_part_m, 1e3 * c.predicted_rms_m,
                  c.mismatch ? ": MISMATCH" : "");
    }
  }
  std::printf("zero 1-sigma from the priors (sites; with identification also the model tolerance) "
              "(deg):");
  for (const auto& j : r.joints) std::printf(" %s %.2f", j.joint.c_str(), j.zero_gauge_sigma_deg);
  std::printf("\nerror / 1-sigma band rms per joint:");
  for (size_t k = 0; k < r.joints.size(); ++k) {
    std::printf(" %s %.2f", r.joints[k].joint.c_str(),
                r.joints[k].sigma_rms_deg > 0 ? main.new_deg[k] / r.joints[k].sigma_rms_deg : 0.0);
  }
  std::printf("\n");
  for (const std::string& w : r.warnings) std::printf("warning: %s\n", w.c_str());
  for (const auto& j : r.joints) {
    for (const std::string& w : j.warnings) std::printf("%s: %s\n", j.joint.c_str(), w.c_str());
  }
  return 0;
}
