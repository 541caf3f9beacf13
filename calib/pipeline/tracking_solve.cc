#include "calib/pipeline/tracking_solve.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>
#include <optional>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace calib::pipeline {
namespace {

// Procrustes is refined by reweighting with this Cauchy scale, so ghost
// markers do not tilt the initial transform; wide because the initial
// angles (manual calibration) are a few degrees off.
constexpr double kKabschScaleM = 0.01;
constexpr int kKabschRounds = 4;
// How often long loops check the progress callback for a cancel.
constexpr int64_t kProgressEveryFrames = 2000;
// Frames per chunk of the final pass: the unit of parallel work and of warm
// starts (~40 ms of solving; the chunk's first frame starts cold).
constexpr int64_t kFinalPassChunkFrames = 1024;

// One frame's mocap positions and visibility in spec marker order.
void FrameTargets(const TrackingInput& in, int64_t frame, Eigen::Matrix3Xd* mocap_m,
                  std::vector<uint8_t>* visible) {
  const SessionData& s = *in.session;
  const int columns = s.num_markers();
  const int markers = static_cast<int>(in.marker_columns.size());
  mocap_m->resize(3, markers);
  visible->assign(markers, 0);
  for (int m = 0; m < markers; ++m) {
    const int c = in.marker_columns[m];
    if (c < 0) continue;
    const size_t cell = static_cast<size_t>(frame) * columns + c;
    if (!s.visible[cell]) continue;
    (*visible)[m] = 1;
    for (int a = 0; a < 3; ++a) (*mocap_m)(a, m) = s.positions_m[3 * cell + a];
  }
}

int CountVisible(const TrackingInput& in, int64_t frame) {
  const SessionData& s = *in.session;
  int n = 0;
  for (int c : in.marker_columns) {
    if (c >= 0 && s.visible[static_cast<size_t>(frame) * s.num_markers() + c]) ++n;
  }
  return n;
}

// The initial angles of a frame, within the limits (0 or the nearest limit
// where the sensor stream does not cover the frame).
// At most `count` (>= 1) of `frames`, every k-th from the first.
AlignmentFrames EveryKth(const AlignmentFrames& frames, int count) {
  AlignmentFrames out;
  const size_t stride = std::max<size_t>(
      (frames.size() + static_cast<size_t>(count) - 1) / static_cast<size_t>(count), 1);
  for (size_t f = 0; f < frames.size(); f += stride) {
    out.mocap_m.push_back(frames.mocap_m[f]);
    out.visible.push_back(frames.visible[f]);
    out.angles_rad.push_back(frames.angles_rad[f]);
  }
  return out;
}

Eigen::VectorXd InitialAngles(const HandKinematics& kin, const TrackingInput& in, int64_t frame) {
  Eigen::VectorXd q = in.initial_angles_rad.col(frame);
  for (int k = 0; k < q.size(); ++k) {
    if (!std::isfinite(q[k])) q[k] = 0;
    q[k] = std::min(std::max(q[k], kin.lower(k)), kin.upper(k));
  }
  return q;
}

// Indices into `eligible` of the joint solve's frames: an even stride of
// max_alternation_frames, then frames added where that left a joint's range
// bin (kCoverageBins over its limits, by the initial angle) or a marker with
// fewer than kCoverageFrames frames, spread evenly over the frames that have
// it. The stride alone samples a pose by how long the session held it; a pose
// visited briefly (a joint at an extreme, a marker seen only there) carries
// information about the sites and the zeros that the common poses do not.
std::vector<size_t> ChooseAlignmentFrames(const HandKinematics& kin,
                                          const std::vector<TrackingInput>& inputs,
                                          const std::vector<std::pair<int, int64_t>>& eligible,
                                          const TrackingOptions& options) {
  constexpr int kCoverageBins = 10;
  constexpr size_t kCoverageFrames = 10;
  const int n = kin.num_joints();
  const int markers = kin.num_markers();
  // Cell c of a frame: joint k's bin (k * bins + bin), then marker m
  // (n * bins + m).
  const int cells = n * kCoverageBins + markers;
  auto cells_of = [&](size_t e, std::vector<int>* out) {
    out->clear();
    const TrackingInput& in = inputs[eligible[e].first];
    const int64_t f = eligible[e].second;
    for (int k = 0; k < n; ++k) {
      const double q = in.initial_angles_rad(k, f);
      const double span = kin.upper(k) - kin.lower(k);
      if (!std::isfinite(q) || !(span > 0)) continue;
      const int bin = std::clamp(static_cast<int>((q - kin.lower(k)) / span * kCoverageBins), 0,
                                 kCoverageBins - 1);
      out->push_back(k * kCoverageBins + bin);
    }
    const SessionData& s = *in.session;
    for (int m = 0; m < markers; ++m) {
      const int c = in.marker_columns[m];
      if (c >= 0 && s.visible[static_cast<size_t>(f) * s.num_markers() + c]) {
        out->push_back(n * kCoverageBins + m);
      }
    }
  };
  std::vector<uint8_t> chosen(eligible.size(), 0);
  std::vector<size_t> have(cells, 0), total(cells, 0);
  std::vector<int> c;
  const size_t stride = (eligible.size() + options.max_alternation_frames - 1) /
                        static_cast<size_t>(options.max_alternation_frames);
  for (size_t e = 0; e < eligible.size(); ++e) {
    cells_of(e, &c);
    const bool take = e % std::max<size_t>(stride, 1) == 0;
    chosen[e] = take;
    for (int cell : c) {
      ++total[cell];
      if (take) ++have[cell];
    }
  }
  // Each short cell takes an even stride over the frames that have it.
  std::vector<size_t> seen(cells, 0);
  for (size_t e = 0; e < eligible.size(); ++e) {
    cells_of(e, &c);
    bool take = false;
    for (int cell : c) {
      const size_t want = std::min(kCoverageFrames, total[cell]);
      if (have[cell] >= want) continue;
      const size_t every = std::max<size_t>(1, total[cell] / want);
      take |= seen[cell] % every == 0;
    }
    for (int cell : c) ++seen[cell];
    if (!take || chosen[e]) continue;
    chosen[e] = 1;
    for (int cell : c) ++have[cell];
  }
  std::vector<size_t> out;
  for (size_t e = 0; e < eligible.size(); ++e) {
    if (chosen[e]) out.push_back(e);
  }
  return out;
}

Eigen::Matrix3Xd ToModel(const SiteTransformState& state, const Eigen::Matrix3Xd& mocap_m) {
  return (state.rotation * mocap_m).colwise() + state.translation_m;
}

}  // namespace

absl::Status TrackingOptions::Validate() const {
  auto bad = [](const char* field, double v, const char* rule) {
    return absl::InvalidArgumentError(absl::StrFormat("%s = %g: %s", field, v, rule));
  };
  if (!(marker_noise_m > 0)) return bad("marker_noise_m", marker_noise_m, "must be > 0");
  if (absl::Status s = model_tolerance.Validate(); !s.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("model_tolerance.", s.message()));
  }
  if (absl::Status s = identifiability.Validate(); !s.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("identifiability.", s.message()));
  }
  if (absl::Status s = consistency.Validate(); !s.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("consistency.", s.message()));
  }
  if (!(loss_scale_m > 0)) return bad("loss_scale_m", loss_scale_m, "must be > 0");
  if (!(identification_step_tolerance_sigma >= 0)) {
    return bad("identification_step_tolerance_sigma", identification_step_tolerance_sigma,
               "must be >= 0");
  }
  if (identification_frames < 50) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "identification_frames = %d: must be >= 50", identification_frames));
  }
  if (max_alternation_frames < 50) {
    return bad("max_alternation_frames", max_alternation_frames, "must be >= 50");
  }
  if (coarse_frames < 50) return bad("coarse_frames", coarse_frames, "must be >= 50");
  if (!(step_tolerance_sigma >= 0)) {
    return bad("step_tolerance_sigma", step_tolerance_sigma, "must be >= 0");
  }
  if (!(coarse_step_tolerance_sigma >= 0)) {
    return bad("coarse_step_tolerance_sigma", coarse_step_tolerance_sigma, "must be >= 0");
  }
  if (max_fit_frames_per_session < 50) {
    return bad("max_fit_frames_per_session", max_fit_frames_per_session, "must be >= 50");
  }
  if (max_alternation_rounds < 1) {
    return bad("max_alternation_rounds", max_alternation_rounds, "must be >= 1");
  }
  if (!(alternation_tolerance >= 0)) {
    return bad("alternation_tolerance", alternation_tolerance, "must be >= 0");
  }
  if (!(max_angle_sigma_rad > 0)) {
    return bad("max_angle_sigma_rad", max_angle_sigma_rad, "must be > 0");
  }
  if (min_visible_markers < 3) {
    return bad("min_visible_markers", min_visible_markers, "must be >= 3");
  }
  if (!(outlier_threshold_m > 0)) {
    return bad("outlier_threshold_m", outlier_threshold_m, "must be > 0");
  }
  if (!(wide_loss_scale_m > 0)) return bad("wide_loss_scale_m", wide_loss_scale_m, "must be > 0");
  if (!(limit_margin_rad >= 0)) {
    return bad("limit_margin_rad", limit_margin_rad, "must be >= 0");
  }
  if (absl::Status s = pose.Validate(); !s.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("pose.", s.message()));
  }
  return absl::OkStatus();
}

absl::StatusOr<TrackingResult> SolveTracking(const HandKinematics& kin,
                                             const std::vector<TrackingInput>& inputs,
                                             const SitePriors& priors,
                                             const TrackingOptions& options,
                                             const ProgressFn& progress, ThreadBudget* threads) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  const int markers = kin.num_markers();
  const int n = kin.num_joints();
  if (inputs.empty()) return absl::InvalidArgumentError("no tracking session given");
  for (const TrackingInput& in : inputs) {
    if (static_cast<int>(in.marker_columns.size()) != markers ||
        in.initial_angles_rad.rows() != n ||
        in.initial_angles_rad.cols() != in.session->num_frames()) {
      return absl::InvalidArgumentError(
          absl::StrFormat("session %s: tracking input has the wrong shape", in.session->id));
    }
  }

  // Frames with enough markers to constrain the hand.
  std::vector<std::pair<int, int64_t>> eligible;
  for (size_t i = 0; i < inputs.size(); ++i) {
    for (int64_t f = 0; f < inputs[i].session->num_frames(); ++f) {
      if (CountVisible(inputs[i], f) >= options.min_visible_markers) {
        eligible.emplace_back(static_cast<int>(i), f);
      }
    }
  }
  constexpr int64_t kMinFrames = 50;
  if (static_cast<int64_t>(eligible.size()) < kMinFrames) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "too few frames: %d tracking frames have at least %d visible markers, need %d",
        eligible.size(), options.min_visible_markers, kMinFrames));
  }

  // The joint solve's frames: spread over all sessions, every joint's range
  // and every marker covered.
  AlignmentFrames frames;
  std::vector<int> frame_inputs;       // input of each alignment frame
  std::vector<int64_t> frame_indices;  // its frame in that session
  for (size_t e : ChooseAlignmentFrames(kin, inputs, eligible, options)) {
    const TrackingInput& in = inputs[eligible[e].first];
    frames.mocap_m.emplace_back();
    frames.visible.emplace_back();
    FrameTargets(in, eligible[e].second, &frames.mocap_m.back(), &frames.visible.back());
    frames.angles_rad.push_back(InitialAngles(kin, in, eligible[e].second));
    frame_inputs.push_back(eligible[e].first);
    frame_indices.push_back(eligible[e].second);
  }

  TrackingResult result;
  result.alternation_frames = static_cast<int>(frames.size());
  result.state.sites = priors.measured;

  // Initial transform: Procrustes between the model's markers at the initial
  // angles and the mocap markers, reweighted against ghosts.
  absl::StatusOr<MjDataPtr> data = kin.composed().model.MakeData();
  if (!data.ok()) return data.status();
  {
    std::vector<Eigen::Vector3d> a, b;
    for (size_t f = 0; f < frames.size(); ++f) {
      kin.composed().SetPose(frames.angles_rad[f], data->get());
      for (int m = 0; m < markers; ++m) {
        if (!frames.visible[f][m]) continue;
        a.push_back(frames.mocap_m[f].col(m));
        b.push_back(HandKinematics::Point(**data, kin.marker_body(m), priors.measured[m]));
      }
    }
    Eigen::Matrix3Xd pa(3, a.size()), pb(3, b.size());
    for (size_t i = 0; i < a.size(); ++i) pa.col(i) = a[i], pb.col(i) = b[i];
    Eigen::VectorXd w = Eigen::VectorXd::Ones(pa.cols());
    for (int round = 0; round < kKabschRounds; ++round) {
      if (absl::Status s = Kabsch(pa, pb, w, &result.state.rotation, &result.state.translation_m);
          !s.ok()) {
        return s;
      }
      const Eigen::Matrix3Xd r =
          ((result.state.rotation * pa).colwise() + result.state.translation_m) - pb;
      for (Eigen::Index i = 0; i < w.size(); ++i) {
        w[i] = 1.0 / (1.0 + r.col(i).squaredNorm() / (kKabschScaleM * kKabschScaleM));
      }
    }
  }

  PoseSolverOptions pose_options = options.pose;
  pose_options.limit_margin = options.limit_margin_rad;
  // One solver per worker, for the alignment frames and the final pass.
  std::vector<std::optional<PoseSolver>> solvers(MaxWorkers(threads));
  for (std::optional<PoseSolver>& solver : solvers) {
    absl::StatusOr<PoseSolver> created = PoseSolver::Create(kin, pose_options);
    if (!created.ok()) return created.status();
    solver.emplace(*std::move(created));
  }
  // Each frame from its own start: independent, so in parallel chunks.
  auto solve_alignment_frames = [&](AlignmentFrames& frames) {
    std::atomic<bool> cancelled{false};
    const int64_t chunks = NumChunks(static_cast<int64_t>(frames.size()), kFinalPassChunkFrames);
    ParallelFor(threads, chunks, [&](int worker, int64_t c) {
      if (cancelled.load()) return;
      if (worker == 0 && progress && !progress(Stage::kAlignment, 0.05)) {
        cancelled = true;
        return;
      }
      const size_t end = std::min(frames.size(), static_cast<size_t>((c + 1) * kFinalPassChunkFrames));
      for (size_t f = static_cast<size_t>(c * kFinalPassChunkFrames); f < end; ++f) {
        solvers[worker]->Solve(ToModel(result.state, frames.mocap_m[f]), frames.visible[f].data(),
                               result.state.sites, &frames.angles_rad[f]);
      }
    });
    return !cancelled.load();
  };

  // The coarse solve's frames: every k-th alignment frame.
  AlignmentFrames coarse_frames = EveryKth(frames, options.coarse_frames);

  // Per-frame angles from the initial transform and measured sites, then
  // everything together (bundle_adjust.h explains why not alternation).
  if (!solve_alignment_frames(coarse_frames) ||
      (progress && !progress(Stage::kAlignment, 0.1))) {
    return StageCancelled(Stage::kAlignment);
  }
  BundleOptions bundle_options;
  bundle_options.marker_noise_m = options.marker_noise_m;
  bundle_options.loss_scale_m = options.loss_scale_m;
  bundle_options.max_iterations = options.max_alternation_rounds;
  bundle_options.relative_tolerance = options.alternation_tolerance;
  bundle_options.limit_margin_rad = options.limit_margin_rad;
  // Graduated robustness: first with a loss scale wide enough that markers
  // whose measured sites are centimetres off still count fully (at the
  // final scale they would be taken for ghosts before their sites had moved,
  // and the fit would settle without them), then at the final scale.
  bundle_options.keep_going = [&](int iteration) {
    return !progress || progress(Stage::kAlignment,
                                 0.1 + 0.8 * std::min(1.0, static_cast<double>(iteration) /
                                                               options.max_alternation_rounds));
  };
  BundleOptions wide = bundle_options;
  wide.loss_scale_m = std::max(options.wide_loss_scale_m, options.loss_scale_m);
  wide.step_tolerance_sigma = options.coarse_step_tolerance_sigma;
  bundle_options.step_tolerance_sigma = options.step_tolerance_sigma;
  // The coarse solve only has to bring the sites near enough for the final
  // scale, which a few hundred frames do as well as thousands at a fraction
  // of the cost; every alignment frame is then solved from its result.
  absl::StatusOr<BundleSummary> coarse =
      SolveBundle(kin, priors, wide, &coarse_frames, &result.state, threads);
  if (!coarse.ok()) return coarse.status();
  if (progress && !progress(Stage::kAlignment, 0.5)) return StageCancelled(Stage::kAlignment);
  if (!solve_alignment_frames(frames)) return StageCancelled(Stage::kAlignment);
  if (options.inspect_fine_bundle) {
    std::vector<std::pair<int, int64_t>> sources(frames.size());
    for (size_t f = 0; f < frames.size(); ++f) sources[f] = {frame_inputs[f], frame_indices[f]};
    options.inspect_fine_bundle(frames, result.state, bundle_options, priors, sources);
  }
  absl::StatusOr<BundleSummary> bundle =
      SolveBundle(kin, priors, bundle_options, &frames, &result.state, threads);
  if (!bundle.ok()) return bundle.status();
  result.rounds = coarse->iterations + bundle->iterations;
  result.converged = bundle->converged;
  result.cost_history = coarse->cost_history;
  result.cost_history.insert(result.cost_history.end(), bundle->cost_history.begin(),
                             bundle->cost_history.end());
  result.consistency = AssessMarkerConsistency(kin, bundle->marker_chi2, bundle->marker_dof,
                                               options.consistency);
  const bool identify =
      options.identification == KinematicIdentification::kAlways ||
      (options.identification == KinematicIdentification::kAuto && result.consistency.mismatch);
  const KinematicParameters params =
      identify ? DefaultKinematicParameters(kin.composed(), EffectiveTolerance(kin.composed().spec,
                                                                               options.model_tolerance))
               : KinematicParameters{};
  if (!params.empty()) {
    AlignmentFrames id_frames = EveryKth(frames, options.identification_frames);
    BundleOptions id_options = bundle_options;
    id_options.step_tolerance_sigma = options.identification_step_tolerance_sigma;
    absl::StatusOr<BundleSummary> identified = SolveBundle(kin, priors, id_options, &id_frames,
                                                           &result.state, threads, &params);
    if (!identified.ok()) return identified.status();
    result.rounds += identified->iterations;
    result.converged = result.converged && identified->converged;
    result.cost_history.insert(result.cost_history.end(), identified->cost_history.begin(),
                               identified->cost_history.end());
    result.corrected_consistency = AssessMarkerConsistency(
        kin, identified->marker_chi2, identified->marker_dof, options.consistency);
    bundle = std::move(identified);
  }
  // The final pass (and the stages after it) see the hand as identified.
  std::optional<HandKinematics> corrected_kin;
  if (!params.empty()) {
    absl::StatusOr<KinematicIdentifiability> analysis =
        AnalyseIdentifiability(bundle->information, params, options.identifiability);
    if (!analysis.ok()) return analysis.status();
    KinematicEstimate estimate;
    estimate.params = params;
    estimate.unprojected_values = result.state.kinematic_values;
    estimate.values = analysis->ProjectOntoIdentified(result.state.kinematic_values, params);
    estimate.analysis = *std::move(analysis);
    {
      const Eigen::MatrixXd& m = bundle->mean_angle_sensitivity;
      const Eigen::MatrixXd cov_mt = bundle->information.ldlt().solve(m.transpose());
      estimate.zero_sigma_rad = (m * cov_mt).diagonal().cwiseMax(0).cwiseSqrt();
    }
    absl::StatusOr<ComposedModel> corrected =
        CorrectedModel(kin.composed(), params, estimate.values);
    if (!corrected.ok()) return corrected.status();
    estimate.corrected = std::make_shared<const ComposedModel>(*std::move(corrected));
    absl::StatusOr<HandKinematics> k = HandKinematics::Create(*estimate.corrected);
    if (!k.ok()) return k.status();
    corrected_kin.emplace(*std::move(k));
    for (std::optional<PoseSolver>& solver : solvers) {
      absl::StatusOr<PoseSolver> created = PoseSolver::Create(*corrected_kin, pose_options);
      if (!created.ok()) return created.status();
      solver.emplace(*std::move(created));
    }
    result.state.kinematic_values = estimate.values;
    result.kinematics = std::move(estimate);
  }

  // How far the manual calibration's angles sit from the markers' (median
  // over the alignment frames): the final pass starts from it where it has
  // no previous frame to start from.
  result.joint_offsets_rad.setZero(n);
  for (int k = 0; k < n; ++k) {
    std::vector<double> d;
    for (size_t f = 0; f < frames.size(); ++f) {
      const double q0 = inputs[frame_inputs[f]].initial_angles_rad(k, frame_indices[f]);
      if (std::isfinite(q0)) d.push_back(frames.angles_rad[f][k] - q0);
    }
    if (d.empty()) continue;
    std::nth_element(d.begin(), d.begin() + d.size() / 2, d.end());
    result.joint_offsets_rad[k] = d[d.size() / 2];
  }

  // Final pass: every frame the fit uses, warm-started from the previous one
  // within fixed chunks of frames, which run in parallel (each chunk starts
  // cold, as a session's first frame does, so the result does not depend on
  // the number of threads).
  const auto start = std::chrono::steady_clock::now();
  int64_t total_frames = 0;
  for (const TrackingInput& in : inputs) {
    total_frames += std::min<int64_t>(in.session->num_frames(), options.max_fit_frames_per_session);
  }
  // What one chunk adds to the statistics, summed over chunks in order.
  struct ChunkStats {
    std::vector<MarkerStats> markers;
    std::vector<double> marker_ss;
    int64_t iterations = 0, fk = 0, frames = 0;
  };
  struct Chunk {
    size_t session;
    int64_t begin, end;  // indices into that session's frames
  };
  std::vector<Chunk> chunks;
  result.sessions.resize(inputs.size());
  for (size_t si = 0; si < inputs.size(); ++si) {
    TrackedSession& out = result.sessions[si];
    const int64_t frames_in = inputs[si].session->num_frames();
    const int64_t step =
        (frames_in + options.max_fit_frames_per_session - 1) / options.max_fit_frames_per_session;
    for (int64_t f = 0; f < frames_in; f += std::max<int64_t>(step, 1)) out.frames.push_back(f);
    const int64_t count = static_cast<int64_t>(out.frames.size());
    out.angles_rad.resize(n, count);
    out.sigma_rad.resize(n, count);
    out.valid_flags.assign(static_cast<size_t>(count) * n, 0);
    for (int64_t b = 0; b < count; b += kFinalPassChunkFrames) {
      chunks.push_back({si, b, std::min(count, b + kFinalPassChunkFrames)});
    }
  }
  std::vector<ChunkStats> chunk_stats(chunks.size());
  std::atomic<int64_t> done_frames{0};
  std::atomic<bool> cancelled{false};
  ParallelFor(threads, static_cast<int64_t>(chunks.size()), [&](int worker, int64_t c) {
    if (cancelled.load()) return;
    // Progress (and so a cancel) is reported from the calling thread only.
    if (worker == 0 && progress &&
        !progress(Stage::kPoses, static_cast<double>(done_frames.load()) / total_frames)) {
      cancelled = true;
      return;
    }
    const Chunk& chunk = chunks[c];
    const TrackingInput& in = inputs[chunk.session];
    TrackedSession& out = result.sessions[chunk.session];
    PoseSolver& solver = *solvers[worker];
    ChunkStats& stats = chunk_stats[c];
    stats.markers.assign(markers, {});
    stats.marker_ss.assign(markers, 0.0);
    Eigen::Matrix3Xd mocap_m;
    std::vector<uint8_t> visible;
    Eigen::VectorXd sigma(n);
    Eigen::VectorXd q;
    bool have_previous = false;
    for (int64_t i = chunk.begin; i < chunk.end; ++i) {
      const int64_t f = out.frames[i];
      FrameTargets(in, f, &mocap_m, &visible);
      int seen = 0;
      for (uint8_t v : visible) seen += v;
      if (!have_previous || seen < options.min_visible_markers) {
        q = InitialAngles(kin, in, f) + result.joint_offsets_rad;
      }
      if (seen < options.min_visible_markers) {
        out.angles_rad.col(i) = q;
        out.sigma_rad.col(i).setConstant(std::numeric_limits<double>::infinity());
        have_previous = false;
        continue;
      }
      const PoseSolveSummary s =
          solver.Solve(ToModel(result.state, mocap_m), visible.data(), result.state.sites, &q);
      stats.iterations += s.iterations;
      stats.fk += s.fk_evaluations;
      have_previous = s.converged;
      solver.AngleSigmas(options.marker_noise_m, &sigma);
      out.angles_rad.col(i) = q;
      out.sigma_rad.col(i) = sigma;
      for (int k = 0; k < n; ++k) {
        out.valid_flags[static_cast<size_t>(i) * n + k] =
            s.converged && !solver.at_bound()[k] && sigma[k] <= options.max_angle_sigma_rad;
      }
      const Eigen::VectorXd& r = solver.residual_norms_m();
      for (int m = 0; m < markers; ++m) {
        if (!visible[m]) continue;
        ++stats.markers[m].visible_samples;
        if (r[m] > options.outlier_threshold_m) {
          ++stats.markers[m].outlier_samples;
        } else {
          stats.marker_ss[m] += r[m] * r[m];
        }
      }
      ++stats.frames;
    }
    done_frames += chunk.end - chunk.begin;
  });
  if (cancelled.load()) return StageCancelled(Stage::kPoses);
  result.markers.assign(markers, {});
  std::vector<double> marker_ss(markers, 0.0);
  int64_t total_iterations = 0, total_fk = 0;
  for (const ChunkStats& stats : chunk_stats) {
    for (int m = 0; m < markers; ++m) {
      result.markers[m].visible_samples += stats.markers[m].visible_samples;
      result.markers[m].outlier_samples += stats.markers[m].outlier_samples;
      marker_ss[m] += stats.marker_ss[m];
    }
    total_iterations += stats.iterations;
    total_fk += stats.fk;
    result.final_frames += stats.frames;
  }
  double all_ss = 0;
  int64_t all_n = 0;
  for (int m = 0; m < markers; ++m) {
    const int64_t inliers = result.markers[m].visible_samples - result.markers[m].outlier_samples;
    result.markers[m].rms_m = inliers > 0 ? std::sqrt(marker_ss[m] / inliers) : 0;
    all_ss += marker_ss[m];
    all_n += inliers;
  }
  result.residual_rms_m = all_n > 0 ? std::sqrt(all_ss / all_n) : 0;
  if (result.final_frames > 0) {
    result.mean_iterations = static_cast<double>(total_iterations) / result.final_frames;
    result.mean_fk_evaluations = static_cast<double>(total_fk) / result.final_frames;
  }
  result.final_pass_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return result;
}

}  // namespace calib::pipeline
