// Hand-written joint solve against Ceres on the same problem (issue 12).
//
// Workload: the simulator (seed 7 by default) on the built-in hand, a
// tracking session of --minutes; the engine runs until its fine joint solve
// (tracking_solve.cc) is about to start, and TrackingOptions::
// inspect_fine_bundle hands out that solve's exact inputs: the alignment's
// frame selection (~1500 frames), the starting transform, sites and angles
// (after the coarse solve and the per-frame pose solves), the options (noise,
// Cauchy scale, limit margin, tolerances) and the site priors. Then, from that
// same start and on 2 threads:
//   hand-written  SolveBundle as the pipeline calls it;
//   ceres ...     the same objective as a Ceres problem (bench/ceres_bundle.h:
//                 per-marker residual blocks with analytic MuJoCo Jacobians,
//                 Cauchy loss, bounds for the joint limits, quaternion
//                 manifold, NormalPrior site priors, frame blocks eliminated)
//                 with SPARSE_SCHUR, DENSE_SCHUR and ITERATIVE_SCHUR
//                 (SCHUR_JACOBI), function_tolerance = the pipeline's relative
//                 tolerance (1e-7) and at most the pipeline's iterations;
//   ... tight     both solvers with their tolerances at ~0, to show the
//                 minimum each can reach and what that buys against the truth.
// Printed per solver: wall and CPU time, iterations, initial and final cost
// (chi-square units, SolveBundle's; the equal initial costs check that the
// problems are the same), the final cost above the lowest any solver found,
// and the error against the simulator's truth: worst and mean site error,
// the transform's rotation and translation, the per-frame angles' RMS (all
// frames and joints; p95 of |error| beside it).
// Second section: one frame's pose solve, PoseSolver against Ceres on the
// same MarkerCost (transform and sites fixed at the hand-written solution),
// over --pose-frames consecutive frames of the session, each warm-started
// from its own previous solution as the final pass does; per-frame wall time
// on one thread, iterations and the angles' RMS against the truth.
// The FK floor (one mj_kinematics, as engine_bench prints it) is measured in
// the same run: the machine is shared, so read ratios rather than seconds.
//
//   taskset -c 0,1 build/bench/bundle_solver_bench [--seed 7] [--minutes 2] [--pose-frames 3000]
//       [--no-tight]
//
// What it showed (seed 7, 2 minutes, 1478 frames, 2 threads; run while the
// shared 2-core machine had a load of 3-11, so wall seconds varied 3x between
// runs and the CPU seconds are the figure to read: the hand-written solve
// took 0.65-0.67 s CPU in each of four runs):
//  - Same problem: every solver reports the same initial cost, 95021.96 chi2.
//  - Speed: at the pipeline's tolerance Ceres takes 78 iterations and 21-28x
//    the hand-written solve's CPU (SPARSE_SCHUR 26.5x, DENSE_SCHUR 28.2x,
//    ITERATIVE_SCHUR 21.5x); it needs 48 iterations just to get down to the
//    cost at which the hand-written solve stops after 8. A Ceres iteration
//    costs ~2.7x the CPU of a hand-written one (~0.22 s against 0.08 s).
//  - Minimum: Ceres stops 72 chi2 above the lowest cost any row found
//    (86171.59, the hand-written solve with its tolerances at 0, 200
//    iterations, still falling); tightened to 1e-14 it ends at the same point
//    on a collapsed step (relative step 9e-15), and started from the
//    hand-written solution it stays there. So the lower point is one Ceres
//    accepts but does not reach from the common start. The hand-written solve
//    at its default stop (0.25 sigma shared step) is 189 chi2 above it.
//  - Against the truth the hand-written default is closer on every figure:
//    worst site 2.21 vs 2.36 mm, transform 0.85 vs 0.91 deg and 13.7 vs 14.1
//    mm, the joints' mean angle error 0.216 vs 0.232 deg rms (start: 2.40 mm,
//    0.92 deg, 13.9 mm, 0.315 deg).
//  - One frame's pose: PoseSolver 40 us CPU and 3.5 iterations per frame,
//    Ceres (DENSE_QR) 437 us and 7.7 (10.8x), angles 2.37 vs 2.43 deg rms
//    against the truth.
#include <mujoco/mujoco.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "bench/bench_timing.h"
#include "bench/ceres_bundle.h"
#include "calib/compose.h"
#include "calib/pipeline/bundle_adjust.h"
#include "calib/pipeline/calibrate.h"
#include "calib/pipeline/pose_solver.h"
#include "calib/sim/simulator.h"
#include "calib/testing/builtin_hand.h"
#include "calib/testing/simulated_session.h"
#include "calib/thread_budget.h"

namespace {

using calib::pipeline::AlignmentFrames;
using calib::pipeline::SiteTransformState;
constexpr double kDeg = M_PI / 180;
constexpr int kThreads = 2;

using calib::bench::CpuSeconds;
using calib::bench::Seconds;

[[noreturn]] void Fail(const char* what, const absl::Status& s) {
  std::fprintf(stderr, "%s: %s\n", what, s.ToString().c_str());
  std::exit(1);
}

// The fine joint solve's inputs, as inspect_fine_bundle hands them out.
struct Problem {
  AlignmentFrames frames;
  SiteTransformState start;
  calib::pipeline::BundleOptions options;
  calib::pipeline::SitePriors priors;
  std::vector<std::pair<int, int64_t>> sources;
};

struct Row {
  std::string solver;
  double wall_s = 0, cpu_s = 0;
  int iterations = 0;
  double initial_cost = 0, final_cost = 0;
  AlignmentFrames frames;
  SiteTransformState state;
  std::string note;
  std::vector<double> cost_trace, seconds_trace;  // Ceres rows: per iteration
};

// Errors of a solution against the simulator's truth.
struct Accuracy {
  double worst_site_mm = 0, mean_site_mm = 0, rotation_deg = 0, translation_mm = 0;
  double angle_rms_deg = 0, angle_p95_deg = 0, angle_bias_deg = 0;
  int at_bound = 0;  // angles on a widened limit
};

Accuracy Measure(const calib::pipeline::HandKinematics& kin, const Row& r, const Problem& p,
                 const calib::sim::Simulation& sim) {
  Accuracy a;
  const size_t markers = r.state.sites.size();
  for (size_t m = 0; m < markers; ++m) {
    const double e = 1e3 * (r.state.sites[m] - sim.truth.true_sites_in_body[m]).norm();
    a.worst_site_mm = std::max(a.worst_site_mm, e);
    a.mean_site_mm += e / static_cast<double>(markers);
  }
  const Eigen::Matrix3d dr = r.state.rotation * sim.truth.mocap_to_model.rotation.transpose();
  a.rotation_deg = Eigen::AngleAxisd(dr).angle() / kDeg;
  a.translation_mm = 1e3 * (r.state.translation_m - sim.truth.mocap_to_model.translation_m).norm();
  // Per-frame angles of the joints the frame sees fully (every marker
  // distal to the joint visible); a joint with a hidden distal marker is as
  // undetermined for one solver as for the other.
  const int n = kin.num_joints();
  std::vector<double> errors;
  Eigen::VectorXd sum = Eigen::VectorXd::Zero(n), count = Eigen::VectorXd::Zero(n);
  double ss = 0;
  for (size_t f = 0; f < r.frames.size(); ++f) {
    // The engine's tracking inputs are the simulation's tracking sessions,
    // in order: here the one, sessions[0].
    const Eigen::MatrixXd& truth = sim.sessions[p.sources[f].first].true_angles_rad;
    for (int k = 0; k < n; ++k) {
      bool seen = !kin.joint_markers(k).empty();
      for (int m : kin.joint_markers(k)) seen = seen && r.frames.visible[f][m];
      if (!seen) continue;
      const double e = (r.frames.angles_rad[f][k] - truth(k, p.sources[f].second)) / kDeg;
      ss += e * e;
      errors.push_back(std::abs(e));
      sum[k] += e, count[k] += 1;
    }
  }
  a.angle_rms_deg = std::sqrt(ss / static_cast<double>(std::max<size_t>(errors.size(), 1)));
  if (!errors.empty()) {
    const size_t i = errors.size() * 95 / 100;
    std::nth_element(errors.begin(), errors.begin() + static_cast<std::ptrdiff_t>(i), errors.end());
    a.angle_p95_deg = errors[i];
  }
  for (const Eigen::VectorXd& q : r.frames.angles_rad) {
    for (int k = 0; k < n; ++k) {
      const double margin = p.options.limit_margin_rad;
      a.at_bound += q[k] <= kin.lower(k) - margin || q[k] >= kin.upper(k) + margin;
    }
  }
  // Each joint's mean error over those frames: the common offset, which is
  // what the sensor fit takes as the zero (the gauge).
  int joints = 0;
  for (int k = 0; k < n; ++k) {
    if (count[k] == 0) continue;
    a.angle_bias_deg += std::pow(sum[k] / count[k], 2);
    ++joints;
  }
  a.angle_bias_deg = std::sqrt(a.angle_bias_deg / std::max(joints, 1));
  return a;
}

// Runs `solve` on a copy of the start (frames, state) and times it; solve
// fills the row's iterations, costs and note.
template <typename Solve>
Row Timed(const char* name, const AlignmentFrames& frames, const SiteTransformState& state,
          Solve solve) {
  Row r;
  r.solver = name, r.frames = frames, r.state = state;
  const auto t0 = std::chrono::steady_clock::now();
  const double cpu0 = CpuSeconds();
  solve(&r);
  r.wall_s = Seconds(t0);
  r.cpu_s = CpuSeconds() - cpu0;
  return r;
}

Row RunHandWritten(const calib::pipeline::HandKinematics& kin, const Problem& p,
                   const calib::pipeline::BundleOptions& options, const char* name) {
  calib::ThreadBudget budget(kThreads);
  calib::ThreadBudget::Lease base = budget.Acquire();  // the caller's slot, as in a job
  return Timed(name, p.frames, p.start, [&](Row* r) {
    absl::StatusOr<calib::pipeline::BundleSummary> s =
        calib::pipeline::SolveBundle(kin, p.priors, options, &r->frames, &r->state, &budget);
    if (!s.ok()) Fail("SolveBundle", s.status());
    r->iterations = s->iterations;
    r->initial_cost = s->initial_cost;
    r->final_cost = s->final_cost;
    r->note = s->converged ? "converged" : "iteration cap";
  });
}

Row RunCeres(const calib::pipeline::HandKinematics& kin, const Problem& p,
             const calib::bench::CeresBundleOptions& options, const char* name,
             const Row* start = nullptr) {
  return Timed(name, start ? start->frames : p.frames, start ? start->state : p.start,
               [&](Row* r) {
                 absl::StatusOr<calib::bench::CeresBundleSummary> s =
                     calib::bench::SolveBundleWithCeres(kin, p.priors, p.options, options,
                                                        &r->frames, &r->state);
                 if (!s.ok()) Fail("SolveBundleWithCeres", s.status());
                 r->iterations = s->iterations;
                 r->initial_cost = s->initial_cost;
                 r->final_cost = s->final_cost;
                 r->note = s->termination;
                 r->cost_trace = s->cost_trace;
                 r->seconds_trace = s->seconds_trace;
               });
}

// One frame of the session in spec marker order, in the model frame of
// `state`.
void SessionFrame(const calib::pipeline::SessionData& s, const std::vector<int>& columns,
                  int64_t f, const SiteTransformState& state, Eigen::Matrix3Xd* targets,
                  std::vector<uint8_t>* visible) {
  const int markers = static_cast<int>(columns.size());
  targets->setZero(3, markers);
  visible->assign(markers, 0);
  for (int m = 0; m < markers; ++m) {
    const size_t cell = static_cast<size_t>(f) * s.num_markers() + columns[m];
    if (columns[m] < 0 || !s.visible[cell]) continue;
    (*visible)[m] = 1;
    const Eigen::Vector3d y(s.positions_m[3 * cell], s.positions_m[3 * cell + 1],
                            s.positions_m[3 * cell + 2]);
    targets->col(m) = state.rotation * y + state.translation_m;
  }
}

void PoseSection(const calib::ComposedModel& hand, const calib::pipeline::HandKinematics& kin,
                 const calib::sim::Simulation& sim, const calib::pipeline::SessionData& session,
                 const Problem& p, const SiteTransformState& state, int count) {
  std::vector<int> columns(kin.num_markers(), -1);
  for (int m = 0; m < kin.num_markers(); ++m) {
    for (int c = 0; c < session.num_markers(); ++c) {
      if (session.marker_ids[c] == hand.spec.markers[m].id) columns[m] = c;
    }
  }
  calib::pipeline::PoseSolverOptions po;
  po.loss_scale_m = p.options.loss_scale_m;
  po.limit_margin = p.options.limit_margin_rad;
  absl::StatusOr<calib::pipeline::PoseSolver> hand_solver = calib::pipeline::PoseSolver::Create(kin, po);
  if (!hand_solver.ok()) Fail("PoseSolver", hand_solver.status());
  absl::StatusOr<calib::bench::CeresPoseSolver> ceres_solver =
      calib::bench::CeresPoseSolver::Create(kin, po.loss_scale_m, po.limit_margin);
  if (!ceres_solver.ok()) Fail("CeresPoseSolver", ceres_solver.status());
  count = static_cast<int>(std::min<int64_t>(count, session.num_frames()));
  // Targets first, so the timed loops only solve.
  std::vector<Eigen::Matrix3Xd> targets(count);
  std::vector<std::vector<uint8_t>> visible(count);
  for (int f = 0; f < count; ++f) SessionFrame(session, columns, f, state, &targets[f], &visible[f]);
  const Eigen::VectorXd cold = Eigen::VectorXd::Zero(kin.num_joints());
  // As in the joint solve's table: the joints each frame sees fully.
  auto seen = [&](int f, int k) {
    bool all = !kin.joint_markers(k).empty();
    for (int m : kin.joint_markers(k)) all = all && visible[f][m];
    return all;
  };
  long seen_count = 0;
  for (int f = 0; f < count; ++f) {
    for (int k = 0; k < kin.num_joints(); ++k) seen_count += seen(f, k);
  }
  struct PoseRow {
    const char* name = "";
    double us_per_frame = 0, cpu_us_per_frame = 0, iterations = 0, rms_deg = 0;
    std::vector<Eigen::VectorXd> q;
  };
  auto run = [&](const char* name, const std::function<int(int, Eigen::VectorXd*)>& solve) {
    PoseRow r;
    r.name = name;
    r.q.resize(count);
    Eigen::VectorXd q = cold;
    long iterations = 0;
    const auto t0 = std::chrono::steady_clock::now();
    const double cpu0 = CpuSeconds();
    for (int f = 0; f < count; ++f) {
      iterations += solve(f, &q);  // warm start: the previous frame's solution
      r.q[f] = q;
    }
    r.us_per_frame = 1e6 * Seconds(t0) / count;
    r.cpu_us_per_frame = 1e6 * (CpuSeconds() - cpu0) / count;
    r.iterations = static_cast<double>(iterations) / count;
    double ss = 0;
    for (int f = 0; f < count; ++f) {
      const Eigen::VectorXd e = r.q[f] - sim.sessions[0].true_angles_rad.col(f);
      for (int k = 0; k < kin.num_joints(); ++k) ss += seen(f, k) ? e[k] * e[k] : 0;
    }
    r.rms_deg = std::sqrt(ss / std::max(seen_count, 1L)) / kDeg;
    return r;
  };
  const PoseRow hw = run("PoseSolver", [&](int f, Eigen::VectorXd* q) {
    return hand_solver->Solve(targets[f], visible[f].data(), state.sites, q).iterations;
  });
  const PoseRow cr = run("ceres DENSE_QR", [&](int f, Eigen::VectorXd* q) {
    return ceres_solver->Solve(targets[f], visible[f].data(), state.sites, q);
  });
  double diff = 0;
  for (int f = 0; f < count; ++f) {
    for (int k = 0; k < kin.num_joints(); ++k) {
      if (seen(f, k)) diff += std::pow(hw.q[f][k] - cr.q[f][k], 2);
    }
  }
  std::printf(
      "\npose solve, one frame (first %d frames of the session, warm-started from the previous "
      "frame's solution, 1 thread; transform and sites of the hand-written solve):\n",
      count);
  std::printf("%-16s %12s %12s %10s %14s   (angles: the joints each frame sees fully)\n",
              "solver", "wall us/frame", "CPU us/frame", "iters", "angle RMS deg");
  for (const PoseRow* r : {&hw, &cr}) {
    std::printf("%-16s %12.1f %12.1f %10.2f %14.3f\n", r->name, r->us_per_frame,
                r->cpu_us_per_frame, r->iterations, r->rms_deg);
  }
  std::printf(
      "ceres / PoseSolver CPU %.1fx, wall %.1fx; RMS difference between their angles %.4f deg\n",
      cr.cpu_us_per_frame / hw.cpu_us_per_frame, cr.us_per_frame / hw.us_per_frame,
              std::sqrt(diff / std::max(seen_count, 1L)) / kDeg);
}

}  // namespace

int main(int argc, char** argv) {
  uint64_t seed = 7;
  double minutes = 2;
  int pose_frames = 3000;
  bool tight = true;
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--seed") && i + 1 < argc)
      seed = std::strtoull(argv[++i], nullptr, 10);
    else if (!std::strcmp(argv[i], "--minutes") && i + 1 < argc)
      minutes = std::atof(argv[++i]);
    else if (!std::strcmp(argv[i], "--pose-frames") && i + 1 < argc)
      pose_frames = std::max(1, std::atoi(argv[++i]));
    else if (!std::strcmp(argv[i], "--no-tight"))
      tight = false;
    else {
      std::fprintf(stderr, "usage: %s [--seed N] [--minutes M] [--pose-frames N] [--no-tight]\n",
                   argv[0]);
      return 2;
    }
  }
  const calib::ComposedModel& hand = calib::testing::BuiltinHand();
  absl::StatusOr<calib::pipeline::HandKinematics> kin = calib::pipeline::HandKinematics::Create(hand);
  if (!kin.ok()) Fail("kinematics", kin.status());

  // The FK floor: mj_kinematics on the composed hand.
  const double fk_s = calib::bench::MeasureFkFloorSeconds(hand);

  calib::sim::SimulatorOptions so;
  so.seed = seed;
  so.motion.duration_s = 60 * minutes;
  so.loop_pairs.clear();  // the joint solve reads the tracking session only
  absl::StatusOr<calib::sim::Simulation> sim = calib::sim::Simulate(hand, so);
  if (!sim.ok()) Fail("simulate", sim.status());
  const std::vector<calib::pipeline::SessionData> sessions =
      calib::testing::SessionsFromSimulation(*sim);

  // Run the engine up to its fine joint solve and take that solve's inputs.
  std::optional<Problem> problem;
  calib::ThreadBudget budget(kThreads);
  calib::pipeline::CalibrationOptions options;
  options.threads = &budget;
  options.use_loop_closure = false;
  options.tracking.inspect_fine_bundle =
      [&](const AlignmentFrames& frames, const SiteTransformState& start,
          const calib::pipeline::BundleOptions& bundle, const calib::pipeline::SitePriors& priors,
          const std::vector<std::pair<int, int64_t>>& sources) {
        problem = Problem{frames, start, bundle, priors, sources};
        problem->options.keep_going = nullptr;
      };
  // Cancel once the inputs are out: the rest of the calibration is not timed.
  // The caller holds the job's base slot (thread_budget.h), as a job does.
  calib::ThreadBudget::Lease engine_base = budget.Acquire();
  const absl::StatusOr<calib::pipeline::CalibrationResult> stopped = calib::pipeline::Calibrate(
      hand, sessions, options,
      [&](calib::pipeline::Stage, double) { return !problem.has_value(); });
  engine_base.Release();
  if (!problem.has_value()) Fail("calibrate (no fine joint solve reached)", stopped.status());
  const Problem& p = *problem;

  int64_t samples = 0;
  for (const auto& v : p.frames.visible) {
    for (uint8_t x : v) samples += x;
  }
  const int markers = kin->num_markers();
  std::printf(
      "workload: seed %llu, %.0f-minute tracking session at 480 Hz (%lld frames); the fine joint "
      "solve's inputs: %zu frames x %d joints, %lld visible marker samples, %d shared unknowns "
      "(transform 6 + %d sites x 3); noise %.2f mm, Cauchy scale %.1f mm, limit margin %.2f rad; "
      "%d threads\n",
      static_cast<unsigned long long>(seed), minutes,
      static_cast<long long>(sessions[0].num_frames()), p.frames.size(), kin->num_joints(),
      static_cast<long long>(samples), 6 + 3 * markers, markers, 1e3 * p.options.marker_noise_m,
      1e3 * p.options.loss_scale_m, p.options.limit_margin_rad, kThreads);
  std::printf("one FK per frame of the problem: %zu x %.2f us = %.2f ms\n", p.frames.size(),
              1e6 * fk_s, 1e3 * fk_s * p.frames.size());

  std::vector<Row> rows;
  rows.push_back(RunHandWritten(*kin, p, p.options, "hand-written"));
  calib::bench::CeresBundleOptions co;
  co.num_threads = kThreads;
  co.max_iterations = p.options.max_iterations;
  co.function_tolerance = p.options.relative_tolerance;
  for (auto [solver, name] : {std::pair{ceres::SPARSE_SCHUR, "ceres SPARSE_SCHUR"},
                              std::pair{ceres::DENSE_SCHUR, "ceres DENSE_SCHUR"},
                              std::pair{ceres::ITERATIVE_SCHUR, "ceres ITERATIVE_SCHUR"}}) {
    co.linear_solver = solver;
    rows.push_back(RunCeres(*kin, p, co, name));
  }
  if (tight) {
    calib::pipeline::BundleOptions t = p.options;
    t.max_iterations = 200;
    t.relative_tolerance = 0;
    t.step_tolerance_sigma = 0;
    t.shared_step_tolerance_m = 0;
    rows.push_back(RunHandWritten(*kin, p, t, "hand-written tight"));
    calib::bench::CeresBundleOptions ct = co;
    ct.linear_solver = ceres::DENSE_SCHUR;
    ct.max_iterations = 200;
    ct.function_tolerance = 1e-14;
    ct.parameter_tolerance = 1e-14;
    ct.gradient_tolerance = 1e-16;
    rows.push_back(RunCeres(*kin, p, ct, "ceres DENSE_SCHUR tight"));
    // Whether Ceres' end point is a different minimum or a stall: Ceres
    // started at the hand-written tight solution.
    const Row from = rows[rows.size() - 2];
    rows.push_back(RunCeres(*kin, p, ct, "ceres DENSE_SCHUR tight from hw", &from));
  }
  double best = rows[0].final_cost;
  for (const Row& r : rows) best = std::min(best, r.final_cost);

  std::printf("\n%-30s %7s %7s %5s %12s %12s %9s %7s %7s %7s %7s %7s %7s %7s %5s\n", "solver", "wall_s",
              "cpu_s", "iters", "cost0_chi2", "cost_chi2", "-best", "site_w", "site_m", "rot_deg",
              "tr_mm", "q_rms", "q_p95", "q_bias", "bound");
  for (const Row& r : rows) {
    const Accuracy a = Measure(*kin, r, p, *sim);
    std::printf("%-30s %7.2f %7.2f %5d %12.2f %12.2f %9.3f %7.3f %7.3f %7.4f %7.3f %7.3f %7.3f %7.3f %5d\n",
                r.solver.c_str(), r.wall_s, r.cpu_s, r.iterations, r.initial_cost, r.final_cost,
                r.final_cost - best, a.worst_site_mm, a.mean_site_mm, a.rotation_deg,
                a.translation_mm, a.angle_rms_deg, a.angle_p95_deg, a.angle_bias_deg, a.at_bound);
  }
  std::printf(
      "(cost in chi2 units, -best: above the lowest final cost of any row; site_w/site_m: worst/"
      "mean site error mm; rot/tr: transform error; q_rms/q_p95: per-frame angle error deg over the "
      "joints each frame sees fully; q_bias: rms over joints of their mean error deg; bound: angles on a widened limit)\n");
  Row start_row;
  start_row.frames = p.frames, start_row.state = p.start;
  const Accuracy start = Measure(*kin, start_row, p, *sim);
  std::printf(
      "start point: site worst %.3f mean %.3f mm, transform %.4f deg %.3f mm, angles rms %.3f "
      "bias %.3f deg\n",
      start.worst_site_mm, start.mean_site_mm, start.rotation_deg, start.translation_mm,
      start.angle_rms_deg, start.angle_bias_deg);
  for (const Row& r : rows) {
    std::printf("%-30s %.1fx hand-written CPU, %.1fx wall, %.0f FK-passes of the problem; %s\n",
                r.solver.c_str(), r.cpu_s / rows[0].cpu_s, r.wall_s / rows[0].wall_s,
                r.wall_s / (fk_s * p.frames.size()), r.note.c_str());
  }

  // Time to the same cost: when each Ceres run first reached the
  // hand-written solve's final cost (its default stop).
  for (const Row& r : rows) {
    if (r.initial_cost <= rows[0].final_cost) continue;  // started below it
    for (size_t i = 0; i < r.cost_trace.size(); ++i) {
      if (r.cost_trace[i] > rows[0].final_cost) continue;
      std::printf("%-30s reached the hand-written's final cost %.2f at iteration %zu, %.2f s wall "
                  "(%.1fx its %.2f s)\n",
                  r.solver.c_str(), rows[0].final_cost, i, r.seconds_trace[i],
                  r.seconds_trace[i] / rows[0].wall_s, rows[0].wall_s);
      break;
    }
  }

  PoseSection(hand, *kin, *sim, sessions[0], p, rows[0].state, pose_frames);
  return 0;
}
