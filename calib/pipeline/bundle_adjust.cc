#include "calib/pipeline/bundle_adjust.h"

#include <Eigen/Cholesky>
#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <utility>

#include "absl/strings/str_format.h"
#include "calib/check.h"
#include "calib/pipeline/bundle_frame_step.h"

namespace calib::pipeline {
namespace {

using internal::BoundedFrameStep;
using internal::DampedFrameSystem;
using internal::FrameBlocks;
using internal::kAngleDamping;
using internal::Skew;

// Shared unknowns: rotation increment, translation, then 3 per site.
int SiteColumn(int m) { return 6 + 3 * m; }

// Frames per chunk of the per-frame loops: the unit of parallel work. The
// chunks' partial sums are added in chunk order, so the result does not
// depend on the number of threads.
constexpr int64_t kFramesPerChunk = 64;
// A frame whose cost rises by more than this in a trial step (chi-square
// units, i.e. beyond what its noise explains) is line-searched on its own.
constexpr double kFrameRiseChi2 = 0.5;
int64_t FrameChunks(size_t frames) {
  return NumChunks(static_cast<int64_t>(frames), kFramesPerChunk);
}

class Bundle {
 public:
  // `kinematics` may be null (no kinematic unknowns); else it must outlive
  // this object, and Init() must succeed before use.
  Bundle(const HandKinematics& kin, const SitePriors& priors, const BundleOptions& options,
         std::vector<MjDataPtr> data, ThreadBudget* threads, const KinematicParameters* kinematics)
      : kin_(kin),
        priors_(priors),
        options_(options),
        data_(std::move(data)),
        threads_(threads),
        params_(kinematics != nullptr && !kinematics->empty() ? kinematics : nullptr) {
    shared_base_ = 6 + 3 * kin.num_markers();
    shared_ = shared_base_ + (params_ != nullptr ? static_cast<int>(params_->size()) : 0);
    marker_params_.resize(kin.num_markers());
    max_marker_columns_ = 9;
    for (int m = 0; m < kin.num_markers() && params_ != nullptr; ++m) {
      const std::vector<int>& joints = kin.marker_joints(m);
      for (size_t i = 0; i < params_->size(); ++i) {
        if (std::binary_search(joints.begin(), joints.end(), (*params_)[i].joint)) {
          marker_params_[m].push_back(static_cast<int>(i));
        }
      }
      max_marker_columns_ = std::max(max_marker_columns_, 9 + static_cast<int>(marker_params_[m].size()));
    }
  }
  absl::Status Init() {
    if (params_ == nullptr) return absl::OkStatus();
    model_ = CopyMjModel(kin_.composed().model.mj());
    if (model_ == nullptr) return absl::InternalError("alignment: MuJoCo could not copy the model");
    return absl::OkStatus();
  }
  int shared() const { return shared_; }
  int shared_base() const { return shared_base_; }

  // Frame f's robust cost at (state, q), on the caller's thread.
  // The model must be prepared for `state` (the last Evaluate's).
  double FrameCost(const SiteTransformState& state, const AlignmentFrames& frames, size_t f,
                   const Eigen::VectorXd& q) const {
    return EvaluateFrame(state, frames, q, f, data_[0].get(), nullptr, nullptr, nullptr);
  }
  ThreadBudget* threads() const { return threads_; }

  // The objective at (state, angles); with blocks non-null also the
  // normal equations (IRLS weights at this point).
  // frame_costs (sized frames.size()) receives each frame's robust cost.
  double Evaluate(const SiteTransformState& state, const AlignmentFrames& frames,
                  const std::vector<Eigen::VectorXd>& angles, std::vector<double>* frame_costs,
                  std::vector<FrameBlocks>* blocks, Eigen::MatrixXd* hgg, Eigen::VectorXd* gg) {
    // The corrected model, read by every worker's FK below.
    if (params_ != nullptr) {
      local_derivatives_ =
          ApplyKinematicCorrections(kin_.composed(), *params_, state.kinematic_values, model_.get());
    }
    const int64_t chunks = FrameChunks(frames.size());
    struct Partial {
      double cost = 0;
      Eigen::MatrixXd hgg;
      Eigen::VectorXd gg;
    };
    std::vector<Partial> partial(chunks);
    if (blocks != nullptr) blocks->resize(frames.size());
    ParallelFor(threads_, chunks, [&](int worker, int64_t c) {
      Partial& p = partial[c];
      if (blocks != nullptr) {
        p.hgg.setZero(shared_, shared_);
        p.gg.setZero(shared_);
      }
      const size_t end = std::min(frames.size(), static_cast<size_t>((c + 1) * kFramesPerChunk));
      for (size_t f = static_cast<size_t>(c * kFramesPerChunk); f < end; ++f) {
        (*frame_costs)[f] = EvaluateFrame(state, frames, angles[f], f, data_[worker].get(),
                                          blocks != nullptr ? &(*blocks)[f] : nullptr, &p.hgg,
                                          &p.gg);
        p.cost += (*frame_costs)[f];
      }
    });
    double cost = 0;
    if (blocks != nullptr) {
      hgg->setZero(shared_, shared_);
      gg->setZero(shared_);
    }
    for (const Partial& p : partial) {
      cost += p.cost;
      if (blocks == nullptr) continue;
      *hgg += p.hgg;
      *gg += p.gg;
    }
    // Site priors: each site at its measured position.
    for (int m = 0; m < kin_.num_markers(); ++m) {
      const double inv_s2 = 1.0 / (priors_.sigma_m[m] * priors_.sigma_m[m]);
      const Eigen::Vector3d e = state.sites[m] - priors_.measured[m];
      cost += inv_s2 * e.squaredNorm();
      if (blocks == nullptr) continue;
      for (int a = 0; a < 3; ++a) {
        (*gg)[SiteColumn(m) + a] += inv_s2 * e[a];
        (*hgg)(SiteColumn(m) + a, SiteColumn(m) + a) += inv_s2;
      }
    }
    // Kinematic priors: each correction within the model tolerance.
    for (int i = 0; params_ != nullptr && i < static_cast<int>(params_->size()); ++i) {
      const double inv_s2 = 1.0 / ((*params_)[i].prior_sigma * (*params_)[i].prior_sigma);
      const double v = state.kinematic_values[i];
      cost += inv_s2 * v * v;
      if (blocks == nullptr) continue;
      (*gg)[shared_base_ + i] += inv_s2 * v;
      (*hgg)(shared_base_ + i, shared_base_ + i) += inv_s2;
    }
    return cost;
  }

  // Per marker, chi2 and dof (BundleSummary) at (state, frames) with the
  // blocks of the last Evaluate there: each frame's leverages from its angle
  // block (the shared unknowns are few against the samples, so they are
  // left out of the count).
  void MarkerConsistency(const SiteTransformState& state, const AlignmentFrames& frames,
                         const std::vector<FrameBlocks>& blocks, const std::vector<double>& lower,
                         const std::vector<double>& upper, std::vector<double>* chi2,
                         std::vector<double>* dof) const {
    const int markers = kin_.num_markers();
    const int n = kin_.num_joints();
    const double inv_noise2 = 1.0 / (options_.marker_noise_m * options_.marker_noise_m);
    // Samples beyond chi2(3) = 30 (p = 1e-6 under the noise model) are
    // outliers, not model error: a ghost a few millimetres off counts ~100.
    const double cut2 = 30 * options_.marker_noise_m * options_.marker_noise_m;
    const int64_t chunks = FrameChunks(frames.size());
    std::vector<Eigen::VectorXd> part_chi2(chunks), part_dof(chunks);
    ParallelFor(threads_, chunks, [&](int worker, int64_t c) {
      part_chi2[c].setZero(markers);
      part_dof[c].setZero(markers);
      mjData* data = data_[worker].get();
      const size_t end = std::min(frames.size(), static_cast<size_t>((c + 1) * kFramesPerChunk));
      for (size_t f = static_cast<size_t>(c * kFramesPerChunk); f < end; ++f) {
        const Eigen::VectorXd& q = frames.angles_rad[f];
        SetPose(q, data);
        // The frame's angle block at these angles, a joint on its bound not
        // free to fit (no leverage), whatever the last step's held flags
        // (they are from the point before).
        Eigen::MatrixXd a = blocks[f].hqq;
        std::vector<uint8_t> bound(n, 0);
        for (int k = 0; k < n; ++k) {
          bound[k] = q[k] <= lower[k] || q[k] >= upper[k];
          if (bound[k]) a.row(k).setZero(), a.col(k).setZero(), a(k, k) = 1;
          a(k, k) += kAngleDamping;
        }
        Eigen::MatrixXd cov = a.llt().solve(Eigen::MatrixXd::Identity(n, n));
        for (int k = 0; k < n; ++k) {
          if (bound[k]) cov.row(k).setZero(), cov.col(k).setZero();
        }
        for (int m = 0; m < markers; ++m) {
          if (!frames.visible[f][m]) continue;
          const Eigen::Vector3d x = HandKinematics::Point(*data, kin_.marker_body(m), state.sites[m]);
          const Eigen::Vector3d r =
              state.rotation * frames.mocap_m[f].col(m) + state.translation_m - x;
          if (r.squaredNorm() > cut2) continue;
          double leverage = 0;
          const std::vector<int>& joints = kin_.marker_joints(m);
          Eigen::Matrix3Xd jq(3, joints.size());
          for (size_t i = 0; i < joints.size(); ++i) {
            jq.col(static_cast<Eigen::Index>(i)) = kin_.JacobianColumn(*data, joints[i], x);
          }
          for (size_t i = 0; i < joints.size(); ++i) {
            for (size_t j = 0; j < joints.size(); ++j) {
              leverage += inv_noise2 * cov(joints[i], joints[j]) *
                          jq.col(static_cast<Eigen::Index>(i)).dot(jq.col(static_cast<Eigen::Index>(j)));
            }
          }
          part_chi2[c][m] += inv_noise2 * r.squaredNorm();
          part_dof[c][m] += 3 - std::min(leverage, 3.0);
        }
      }
    });
    chi2->assign(markers, 0.0);
    dof->assign(markers, 0.0);
    for (int64_t c = 0; c < chunks; ++c) {
      for (int m = 0; m < markers; ++m) (*chi2)[m] += part_chi2[c][m], (*dof)[m] += part_dof[c][m];
    }
  }

 private:
  // The model the markers are predicted with: the nominal one, or its
  // corrected copy when there are kinematic unknowns.
  const mjModel& Mj() const { return params_ != nullptr ? *model_ : kin_.composed().model.mj(); }
  // FK of the frame's angles on that model.
  void SetPose(const Eigen::VectorXd& q, mjData* data) const {
    for (int k = 0; k < kin_.num_joints(); ++k) {
      data->qpos[kin_.composed().sensor_qpos_addresses[k]] = q[k];
    }
    mj_kinematics(&Mj(), data);
  }

  // Frame f's robust cost; with b non-null also its blocks, and its share of
  // the shared normal equations added to *hgg, *gg.
  double EvaluateFrame(const SiteTransformState& state, const AlignmentFrames& frames,
                       const Eigen::VectorXd& q, size_t f, mjData* data, FrameBlocks* b,
                       Eigen::MatrixXd* hgg, Eigen::VectorXd* gg) const {
    const double c2 = options_.loss_scale_m * options_.loss_scale_m;
    const double inv_noise2 = 1.0 / (options_.marker_noise_m * options_.marker_noise_m);
    const int n = kin_.num_joints();
    double cost = 0;
    Eigen::Matrix<double, 3, Eigen::Dynamic, 0, 3, 16> jq;
    Eigen::Matrix3Xd jg(3, max_marker_columns_);
    const mjModel& model = Mj();
    SetPose(q, data);
    if (b != nullptr) {
      b->hqq.setZero(n, n);
      b->hqg.setZero(n, shared_);
      b->gq.setZero(n);
    }
    for (int m = 0; m < kin_.num_markers(); ++m) {
      if (!frames.visible[f][m]) continue;
      const int body = kin_.marker_body(m);
      const Eigen::Vector3d x = HandKinematics::Point(*data, body, state.sites[m]);
      const Eigen::Vector3d u = state.rotation * frames.mocap_m[f].col(m);
      const Eigen::Vector3d r = u + state.translation_m - x;
      const double s = r.squaredNorm();
      cost += c2 * inv_noise2 * std::log1p(s / c2);
      if (b == nullptr) continue;
      // This residual touches its joints, the transform and its site.
      const std::vector<int>& joints = kin_.marker_joints(m);
      const int k = static_cast<int>(joints.size());
      jq.resize(3, k);
      for (int a = 0; a < k; ++a) jq.col(a) = -kin_.JacobianColumn(*data, joints[a], x);
      jg.block<3, 3>(0, 0) = -Skew(u);
      jg.block<3, 3>(0, 3).setIdentity();
      jg.block<3, 3>(0, 6) =
          -Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(data->xmat + 9 * body);
      const std::vector<int>& kp = marker_params_[m];
      const int g = 9 + static_cast<int>(kp.size());
      for (size_t i = 0; i < kp.size(); ++i) {
        const KinematicParameter& p = (*params_)[kp[i]];
        jg.col(9 + static_cast<Eigen::Index>(i)) =
            -KinematicColumn(model, *data, kin_.composed().sensor_joint_ids[p.joint], p.kind,
                             local_derivatives_[kp[i]], x);
      }
      const double w = inv_noise2 / (1.0 + s / c2);
      auto gcol = [&](int a) {
        return a < 6 ? a : a < 9 ? SiteColumn(m) + a - 6 : shared_base_ + kp[a - 9];
      };
      for (int a = 0; a < k; ++a) {
        b->gq[joints[a]] += w * jq.col(a).dot(r);
        for (int c = 0; c < k; ++c) b->hqq(joints[a], joints[c]) += w * jq.col(a).dot(jq.col(c));
        for (int c = 0; c < g; ++c) b->hqg(joints[a], gcol(c)) += w * jq.col(a).dot(jg.col(c));
      }
      for (int a = 0; a < g; ++a) {
        (*gg)[gcol(a)] += w * jg.col(a).dot(r);
        for (int c = 0; c < g; ++c) (*hgg)(gcol(a), gcol(c)) += w * jg.col(a).dot(jg.col(c));
      }
    }
    return cost;
  }

  const HandKinematics& kin_;
  const SitePriors& priors_;
  const BundleOptions& options_;
  std::vector<MjDataPtr> data_;  // one per worker of ParallelFor
  ThreadBudget* threads_;
  const KinematicParameters* params_;  // null: no kinematic unknowns
  MjModelPtr model_;                   // the corrected model, with params_
  std::vector<Eigen::Vector3d> local_derivatives_;
  std::vector<std::vector<int>> marker_params_;  // parameters moving each marker
  int max_marker_columns_ = 9;
  int shared_base_ = 0;  // transform and sites
  int shared_ = 0;       // and the kinematic parameters
};

}  // namespace

namespace internal {

Eigen::Matrix3d Skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d s;
  s << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return s;
}

SiteTransformState ApplySharedStep(const SiteTransformState& state, const Eigen::VectorXd& step) {
  SiteTransformState out = state;
  const Eigen::Vector3d theta = step.head<3>();
  if (theta.norm() > 0) {
    out.rotation =
        Eigen::AngleAxisd(theta.norm(), theta.normalized()).toRotationMatrix() * state.rotation;
  }
  out.translation_m += step.segment<3>(3);
  for (size_t m = 0; m < out.sites.size(); ++m) {
    out.sites[m] += step.segment<3>(SiteColumn(static_cast<int>(m)));
  }
  return out;
}

}  // namespace internal

absl::Status BundleOptions::Validate() const {
  if (!(marker_noise_m > 0)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("marker_noise_m = %g: must be > 0", marker_noise_m));
  }
  if (!(loss_scale_m > 0)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("loss_scale_m = %g: must be > 0", loss_scale_m));
  }
  if (max_iterations < 1) {
    return absl::InvalidArgumentError(
        absl::StrFormat("max_iterations = %d: must be >= 1", max_iterations));
  }
  if (!(limit_margin_rad >= 0)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("limit_margin_rad = %g: must be >= 0", limit_margin_rad));
  }
  if (!(shared_step_tolerance_m >= 0)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("shared_step_tolerance_m = %g: must be >= 0", shared_step_tolerance_m));
  }
  if (!(step_tolerance_sigma >= 0)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("step_tolerance_sigma = %g: must be >= 0", step_tolerance_sigma));
  }
  if (!(relative_tolerance >= 0)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("relative_tolerance = %g: must be >= 0", relative_tolerance));
  }
  return absl::OkStatus();
}

absl::StatusOr<BundleSummary> SolveBundle(const HandKinematics& kin, const SitePriors& priors,
                                          const BundleOptions& options, AlignmentFrames* frames,
                                          SiteTransformState* state, ThreadBudget* threads,
                                          const KinematicParameters* kinematics) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  const int markers = kin.num_markers();
  const int n = kin.num_joints();
  if (static_cast<int>(priors.measured.size()) != markers ||
      static_cast<int>(priors.sigma_m.size()) != markers ||
      static_cast<int>(state->sites.size()) != markers) {
    return absl::InvalidArgumentError(
        absl::StrFormat("site priors / state: expected %d markers", markers));
  }
  for (int m = 0; m < markers; ++m) {
    if (!(priors.sigma_m[m] > 0)) {
      return absl::InvalidArgumentError(
          absl::StrFormat("site prior sigma of marker %d = %g: must be > 0", m, priors.sigma_m[m]));
    }
  }
  bool any_visible = false;
  for (size_t f = 0; f < frames->size(); ++f) {
    if (frames->angles_rad[f].size() != n || frames->mocap_m[f].cols() != markers ||
        static_cast<int>(frames->visible[f].size()) != markers) {
      return absl::InvalidArgumentError(absl::StrFormat("alignment frame %d: wrong sizes", f));
    }
    for (uint8_t v : frames->visible[f]) any_visible |= v != 0;
  }
  if (!any_visible) {
    return absl::FailedPreconditionError("no marker is visible in any frame used for alignment");
  }

  absl::StatusOr<std::vector<MjDataPtr>> data = MakeDataPerWorker(kin, threads);
  if (!data.ok()) return data.status();
  const int num_params = kinematics != nullptr ? static_cast<int>(kinematics->size()) : 0;
  if (state->kinematic_values.size() == 0) state->kinematic_values.setZero(num_params);
  if (state->kinematic_values.size() != num_params) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "state: %d kinematic values for %d parameters", state->kinematic_values.size(), num_params));
  }
  for (int i = 0; i < num_params; ++i) {
    const KinematicParameter& p = (*kinematics)[i];
    if (!(p.prior_sigma > 0) || p.joint < 0 || p.joint >= n ||
        kin.composed().model.GetJointType(kin.composed().sensor_joint_ids[p.joint]) !=
            JointType::kHinge) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "kinematic parameter %d: needs a hinge sensor joint and prior_sigma > 0", i));
    }
  }
  Bundle bundle(kin, priors, options, *std::move(data), threads, kinematics);
  if (absl::Status s = bundle.Init(); !s.ok()) return s;
  // The limits, widened so that joints resting at a stop scatter both ways
  // (a clamp makes their residuals one-sided, and the sites absorb that).
  std::vector<double> lower(n), upper(n);
  for (int k = 0; k < n; ++k) {
    lower[k] = kin.lower(k) - options.limit_margin_rad;
    upper[k] = kin.upper(k) + options.limit_margin_rad;
  }
  for (Eigen::VectorXd& q : frames->angles_rad) {
    for (int k = 0; k < n; ++k) q[k] = std::min(std::max(q[k], lower[k]), upper[k]);
  }
  const int shared = bundle.shared();

  BundleSummary summary;
  std::vector<FrameBlocks> blocks;
  Eigen::MatrixXd hgg;
  Eigen::VectorXd gg;
  std::vector<double> frame_costs(frames->size()), trial_frame_costs(frames->size());
  double cost =
      bundle.Evaluate(*state, *frames, frames->angles_rad, &frame_costs, &blocks, &hgg, &gg);
  summary.initial_cost = cost;
  double lambda = 1e-4;
  std::vector<Eigen::VectorXd> trial_angles(frames->size());
  // Per frame f, with A_f = L_f L_f' its damped angle block: L_f, and
  // W_f = L_f^-1 hqg_f stacked per chunk (rows n*(f - chunk start)), and
  // v_f = L_f^-1 gq_f. Then the Schur complement is hgg - sum W_f' W_f, one
  // rank update per chunk, and the angle step -L_f'^-1 (v_f + W_f x).
  std::vector<Eigen::MatrixXd> frame_l(frames->size());
  std::vector<Eigen::MatrixXd> chunk_w(FrameChunks(frames->size()));
  std::vector<Eigen::VectorXd> frame_v(frames->size());
  Eigen::LDLT<Eigen::MatrixXd> ldlt;
  bool held_valid = false;
  // Per frame: hold joints on a bound whose gradient points outward, then
  // eliminate the frame's angles: the Schur complement onto the shared block
  // at damping `damping` and its right-hand side.
  auto reduce = [&](double damping, Eigen::MatrixXd* schur_out, Eigen::VectorXd* rhs_out) {
    Eigen::MatrixXd& schur = *schur_out;
    Eigen::VectorXd& rhs = *rhs_out;
    schur = hgg;
    schur.diagonal() += damping * hgg.diagonal();
    rhs = gg;
    const int64_t chunks = FrameChunks(frames->size());
    std::vector<Eigen::MatrixXd> schur_part(chunks);
    std::vector<Eigen::VectorXd> rhs_part(chunks);
    ParallelFor(threads, chunks, [&](int, int64_t c) {
      rhs_part[c].setZero(shared);
      Eigen::LLT<Eigen::MatrixXd> frame_llt;
      const size_t begin = static_cast<size_t>(c * kFramesPerChunk);
      const size_t end = std::min(frames->size(), begin + kFramesPerChunk);
      Eigen::MatrixXd& w = chunk_w[c];
      w.resize(static_cast<Eigen::Index>(end - begin) * n, shared);
      for (size_t f = begin; f < end; ++f) {
        FrameBlocks& b = blocks[f];
        const Eigen::VectorXd& q = frames->angles_rad[f];
        if (!held_valid) {
          b.held.assign(n, 0);
          for (int k = 0; k < n; ++k) {
            b.held[k] = (q[k] <= lower[k] && b.gq[k] > 0) || (q[k] >= upper[k] && b.gq[k] < 0);
          }
        }
        Eigen::MatrixXd a, hqg;
        Eigen::VectorXd gq;
        DampedFrameSystem(b, damping, &a, &hqg, &gq);
        // A_f is positive definite: J'WJ plus a positive diagonal.
        frame_llt.compute(a);
        frame_l[f] = frame_llt.matrixL();
        auto wf = w.middleRows(static_cast<Eigen::Index>(f - begin) * n, n);
        wf = frame_llt.matrixL().solve(hqg);
        frame_v[f] = frame_llt.matrixL().solve(gq);
        rhs_part[c].noalias() -= wf.transpose() * frame_v[f];
      }
      schur_part[c].setZero(shared, shared);
      schur_part[c].selfadjointView<Eigen::Lower>().rankUpdate(w.transpose(), -1.0);
    });
    Eigen::MatrixXd reduction = Eigen::MatrixXd::Zero(shared, shared);
    for (int64_t c = 0; c < chunks; ++c) {
      reduction += schur_part[c];
      rhs += rhs_part[c];
    }
    schur += reduction.selfadjointView<Eigen::Lower>();
    held_valid = true;
  };
  while (summary.iterations < options.max_iterations) {
    if (options.keep_going && !options.keep_going(summary.iterations)) {
      return absl::CancelledError("calibration cancelled during alignment");
    }
    ++summary.iterations;
    Eigen::MatrixXd schur;
    Eigen::VectorXd rhs;
    reduce(lambda, &schur, &rhs);
    ldlt.compute(schur);
    const Eigen::VectorXd step_shared = ldlt.solve(-rhs);
    if (!step_shared.allFinite()) break;
    for (size_t f = 0; f < frames->size(); ++f) {
      const size_t c = f / kFramesPerChunk;
      const auto wf = chunk_w[c].middleRows(static_cast<Eigen::Index>(f - c * kFramesPerChunk) * n, n);
      trial_angles[f] = frames->angles_rad[f] -
                        frame_l[f].triangularView<Eigen::Lower>().transpose().solve(
                            frame_v[f] + wf * step_shared);
      bool inside = true;
      for (int k = 0; k < n; ++k) {
        inside &= trial_angles[f][k] >= lower[k] && trial_angles[f][k] <= upper[k];
      }
      if (!inside) {
        trial_angles[f] =
            BoundedFrameStep(blocks[f], lambda, step_shared, frames->angles_rad[f], lower, upper);
      }
    }
    // Converged once the shared unknowns stop moving (the rotation's step
    // counted at a 0.1 m lever): the per-frame angles are re-solved by the
    // final pass anyway, and chasing their ill-conditioned valleys to the
    // last digit would cost iterations for nothing.
    double shared_step_m = 0.1 * step_shared.head<3>().norm();
    for (int i = 3; i < bundle.shared_base(); i += 3) {
      shared_step_m = std::max(shared_step_m, step_shared.segment<3>(i).norm());
    }
    for (int i = 0; i < num_params; ++i) {
      const double lever_m =
          (*kinematics)[i].kind == KinematicParameterKind::kAxisTilt ? 0.1 : 1.0;
      shared_step_m = std::max(shared_step_m, lever_m * std::abs(step_shared[bundle.shared_base() + i]));
    }
    SiteTransformState trial = internal::ApplySharedStep(*state, step_shared);
    trial.kinematic_values += step_shared.tail(num_params);
    double trial_cost = bundle.Evaluate(trial, *frames, trial_angles, &trial_frame_costs,
                                        nullptr, nullptr, nullptr);
    // A few frames (a joint their markers barely see, far from its
    // linearisation) rise by tens of chi-square units while the rest fall,
    // and alone got the whole step rejected. The frames are independent
    // given the shared unknowns, so each such frame takes the best of a full,
    // half or no angle step at the trial's shared unknowns.
    for (size_t f = 0; f < frames->size(); ++f) {
      if (trial_frame_costs[f] <= frame_costs[f] + kFrameRiseChi2) continue;
      const Eigen::VectorXd full = trial_angles[f];
      for (double fraction : {0.5, 0.0}) {
        const Eigen::VectorXd q =
            frames->angles_rad[f] + fraction * (full - frames->angles_rad[f]);
        const double c = bundle.FrameCost(trial, *frames, f, q);
        if (c < trial_frame_costs[f]) {
          trial_cost += c - trial_frame_costs[f];
          trial_frame_costs[f] = c;
          trial_angles[f] = q;
        }
      }
    }
    const double step_sigma = std::sqrt(std::max(0.0, step_shared.dot(schur * step_shared)));
    if (trial_cost < cost) {
      const double decrease = cost - trial_cost;
      *state = std::move(trial);
      frames->angles_rad.swap(trial_angles);
      cost = bundle.Evaluate(*state, *frames, frames->angles_rad, &frame_costs, &blocks, &hgg,
                             &gg);
      held_valid = false;
      summary.cost_history.push_back(cost);
      lambda = std::max(lambda * 0.25, 1e-9);
      if (decrease <= options.relative_tolerance * cost || step_sigma < options.step_tolerance_sigma ||
          shared_step_m < options.shared_step_tolerance_m) {
        summary.converged = true;
        break;
      }
    } else {
      lambda *= 8;
      if (lambda > 1e8) {
        summary.converged = true;  // no descent left at machine precision
        break;
      }
    }
  }
  summary.final_cost = cost;
  bundle.MarkerConsistency(*state, *frames, blocks, lower, upper, &summary.marker_chi2,
                           &summary.marker_dof);
  if (num_params > 0) {
    // At the solution (blocks, hgg and gg are always at *state), undamped.
    held_valid = false;
    Eigen::VectorXd unused;
    reduce(0.0, &summary.information, &unused);
    // d q_f / d x = -A_f^-1 hqg_f = -L_f'^-1 W_f, averaged over the frames.
    summary.mean_angle_sensitivity.setZero(n, shared);
    for (size_t f = 0; f < frames->size(); ++f) {
      const size_t c = f / kFramesPerChunk;
      const auto wf =
          chunk_w[c].middleRows(static_cast<Eigen::Index>(f - c * kFramesPerChunk) * n, n);
      summary.mean_angle_sensitivity.noalias() -=
          frame_l[f].triangularView<Eigen::Lower>().transpose().solve(wf);
    }
    summary.mean_angle_sensitivity /= static_cast<double>(std::max<size_t>(frames->size(), 1));
  }
  return summary;
}


}  // namespace calib::pipeline
