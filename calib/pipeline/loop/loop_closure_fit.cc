#include "calib/pipeline/loop/loop_closure_fit.h"

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "calib/check.h"
#include "calib/pipeline/loop/loop_test.h"

namespace calib::pipeline {
namespace {

// Paper III-C estimates the two thumb base angles (gamma_1, gamma_2).
constexpr int kAutomaticBaseJointCount = 2;
// Scaled eigenvalue ratio below which the normal matrix counts as singular:
// far below any weakly determined but usable direction (~1e-6 and up), well
// above double rounding of a rank-deficient matrix (~1e-16).
constexpr double kSingularRatio = 1e-12;
// Coverage of a base joint's range below which its gain is mostly
// extrapolated (warning).
constexpr double kLowCoverageFraction = 0.3;

absl::Status FieldError(const char* field, double value, const char* rule) {
  return absl::InvalidArgumentError(
      absl::StrFormat("LoopClosureOptions.%s = %g: %s", field, value, rule));
}

// One loop session, prepared once: the frames and every fixed joint angle.
struct SessionWork {
  const SessionData* session = nullptr;
  LoopFrames frames;
  double contact_m = 0;
  int thumb_site = -1, finger_site = -1;
  // All sensor angles per frame (num_sensors x frames); the base joints' rows
  // are rewritten at every evaluation.
  Eigen::MatrixXd q;
  // Per base joint: whether it moves the thumb tip / the finger tip here, and
  // its uncorrected angle base(raw) per frame (0 when it moves neither).
  std::vector<bool> moves_thumb, moves_finger;
  Eigen::MatrixXd base;  // base joints x frames
};

struct Evaluation {
  double cost = 0;          // robust data cost + prior
  Eigen::MatrixXd hessian;  // Gauss-Newton (IRLS) normal matrix, data + prior
  Eigen::MatrixXd hessian_data;
  Eigen::VectorXd gradient;
  std::vector<double> sum_sq_m2;  // per session, unweighted residuals
};

class Problem {
 public:
  Problem(const HandKinematics& kin, std::vector<SessionWork> work, std::vector<int> base,
          const LoopClosureOptions& options, MjDataPtr data)
      : kin_(kin),
        work_(std::move(work)),
        base_(std::move(base)),
        options_(options),
        data_(std::move(data)) {}

  int num_unknowns() const { return 2 * static_cast<int>(base_.size()); }

  // Cost, normal matrix and gradient at theta = (offset_0, gain_0, ...).
  Evaluation Evaluate(const Eigen::VectorXd& theta) {
    const int n = num_unknowns();
    Evaluation e;
    e.hessian_data = Eigen::MatrixXd::Zero(n, n);
    e.gradient = Eigen::VectorXd::Zero(n);
    const double s = options_.loss_scale_m;
    const ComposedModel& composed = kin_.composed();
    Eigen::VectorXd jac(n);
    for (SessionWork& w : work_) {
      double sum_sq = 0;
      for (Eigen::Index f = 0; f < w.q.cols(); ++f) {
        for (size_t p = 0; p < base_.size(); ++p) {
          if (w.moves_thumb[p] || w.moves_finger[p]) {
            w.q(base_[p], f) = theta[2 * p] + theta[2 * p + 1] * w.base(p, f);
          }
        }
        composed.SetPose(w.q.col(f), data_.get());
        const Eigen::Map<const Eigen::Vector3d> c_th(data_->site_xpos + 3 * w.thumb_site);
        const Eigen::Map<const Eigen::Vector3d> c_fi(data_->site_xpos + 3 * w.finger_site);
        const Eigen::Vector3d delta = c_th - c_fi;
        const double dist = delta.norm();
        const double r = dist - w.contact_m;
        sum_sq += r * r;
        const double u = r / s;
        double rho, weight;  // rho(u) and the IRLS weight rho'(u) / u
        if (options_.loss == fit::RobustLoss::kHuber) {
          const double a = std::abs(u);
          rho = a <= 1 ? 0.5 * u * u : a - 0.5;
          weight = a <= 1 ? 1 : 1 / a;
        } else {
          rho = 0.5 * std::log1p(u * u);
          weight = 1 / (1 + u * u);
        }
        e.cost += rho;
        // Coincident centres have no contact normal; such a frame (impossible
        // for real contact, at 2 x radius apart) adds no gradient.
        if (dist < 1e-12) continue;
        const Eigen::Vector3d normal = delta / dist;
        jac.setZero();
        for (size_t p = 0; p < base_.size(); ++p) {
          double dq = 0;  // d r / d angle of base joint p
          if (w.moves_thumb[p]) dq += normal.dot(kin_.JacobianColumn(*data_, base_[p], c_th));
          if (w.moves_finger[p]) dq -= normal.dot(kin_.JacobianColumn(*data_, base_[p], c_fi));
          jac[2 * p] = dq / s;                     // d q / d offset = 1
          jac[2 * p + 1] = dq * w.base(p, f) / s;  // d q / d gain = base(raw)
        }
        e.hessian_data.selfadjointView<Eigen::Lower>().rankUpdate(jac, weight);
        e.gradient += weight * u * jac;
      }
      e.sum_sq_m2.push_back(sum_sq);
    }
    e.hessian = e.hessian_data.selfadjointView<Eigen::Lower>();
    e.hessian_data = e.hessian;
    if (std::isfinite(options_.gain_prior_sigma)) {
      const double inv_var = 1 / (options_.gain_prior_sigma * options_.gain_prior_sigma);
      for (size_t p = 0; p < base_.size(); ++p) {
        const double dg = theta[2 * p + 1] - 1;
        e.cost += 0.5 * inv_var * dg * dg;
        e.hessian(2 * p + 1, 2 * p + 1) += inv_var;
        e.gradient[2 * p + 1] += inv_var * dg;
      }
    }
    return e;
  }

  std::string UnknownName(int i) const {
    return absl::StrCat(kin_.joint_name(base_[i / 2]), i % 2 == 0 ? ".offset" : ".gain");
  }

  // "0.71 THJ5.offset - 0.70 THJ4.offset" (components >= 0.1 only).
  std::string Direction(const Eigen::VectorXd& v) const {
    std::string out;
    for (int i = 0; i < v.size(); ++i) {
      if (std::abs(v[i]) < 0.1) continue;
      if (out.empty()) {
        absl::StrAppendFormat(&out, "%.2f %s", v[i], UnknownName(i));
      } else {
        absl::StrAppendFormat(&out, " %c %.2f %s", v[i] < 0 ? '-' : '+', std::abs(v[i]),
                              UnknownName(i));
      }
    }
    return out;
  }

  // Joints with a component >= 0.3 in v.
  std::string Joints(const Eigen::VectorXd& v) const {
    std::vector<std::string> names;
    for (size_t p = 0; p < base_.size(); ++p) {
      if (std::max(std::abs(v[2 * p]), std::abs(v[2 * p + 1])) >= 0.3) {
        names.push_back(kin_.joint_name(base_[p]));
      }
    }
    return absl::StrJoin(names, ", ");
  }

  const std::vector<SessionWork>& work() const { return work_; }

 private:
  const HandKinematics& kin_;
  std::vector<SessionWork> work_;
  std::vector<int> base_;
  const LoopClosureOptions& options_;
  MjDataPtr data_;
};

// Eigen-decomposition of the Jacobi-scaled (unit diagonal) matrix; a zero
// diagonal entry stays unscaled (and gives a zero eigenvalue).
Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> ScaledEigen(const Eigen::MatrixXd& h) {
  Eigen::VectorXd d(h.rows());
  for (Eigen::Index i = 0; i < h.rows(); ++i) d[i] = h(i, i) > 0 ? 1 / std::sqrt(h(i, i)) : 1;
  return Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(d.asDiagonal() * h * d.asDiagonal());
}

}  // namespace

absl::Status LoopClosureOptions::Validate() const {
  if (!std::isfinite(clock_offset_s))
    return FieldError("clock_offset_s", clock_offset_s, "must be finite");
  if (max_frames_per_session < 0) {
    return FieldError("max_frames_per_session", max_frames_per_session, "must be >= 0 (0 = all)");
  }
  if (min_frames < 1) return FieldError("min_frames", min_frames, "must be >= 1");
  if (!(loss_scale_m > 0 && std::isfinite(loss_scale_m))) {
    return FieldError("loss_scale_m", loss_scale_m, "must be finite and > 0");
  }
  if (!(gain_prior_sigma > 0)) {
    return FieldError("gain_prior_sigma", gain_prior_sigma, "must be > 0 (+inf: no prior)");
  }
  if (max_iterations < 1) return FieldError("max_iterations", max_iterations, "must be >= 1");
  if (!(tolerance > 0 && std::isfinite(tolerance))) {
    return FieldError("tolerance", tolerance, "must be finite and > 0");
  }
  if (!(weak_direction_ratio > 0 && weak_direction_ratio < 1)) {
    return FieldError("weak_direction_ratio", weak_direction_ratio, "must be in (0, 1)");
  }
  for (size_t i = 0; i < base_joints.size(); ++i) {
    for (size_t j = 0; j < i; ++j) {
      if (base_joints[i] == base_joints[j]) {
        return absl::InvalidArgumentError(
            absl::StrFormat("LoopClosureOptions.base_joints[%d] = \"%s\": repeats base_joints[%d]",
                            i, base_joints[i], j));
      }
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<std::vector<int>> AutomaticBaseJoints(const HandKinematics& kin, int thumb,
                                                     const std::vector<int>& others) {
  const ComposedModel& composed = kin.composed();
  const mjModel& m = composed.model.mj();
  // Sensor joints from the thumb tip up to the root; within a body MuJoCo
  // applies its joints in order, so the last one listed is the most distal.
  std::vector<int> tip_to_root;
  for (int b = kin.fingertip_body(thumb); b > 0; b = m.body_parentid[b]) {
    for (int j = m.body_jntadr[b] + m.body_jntnum[b] - 1; j >= m.body_jntadr[b]; --j) {
      const auto it =
          std::find(composed.sensor_joint_ids.begin(), composed.sensor_joint_ids.end(), j);
      if (it != composed.sensor_joint_ids.end()) {
        tip_to_root.push_back(static_cast<int>(it - composed.sensor_joint_ids.begin()));
      }
    }
  }
  std::vector<int> out;
  for (auto it = tip_to_root.rbegin(); it != tip_to_root.rend(); ++it) {
    bool shared = false;
    for (int f : others) {
      const std::vector<int>& fj = kin.fingertip_joints(f);
      shared = shared || std::binary_search(fj.begin(), fj.end(), *it);
    }
    if (!shared) out.push_back(*it);
    if (static_cast<int>(out.size()) == kAutomaticBaseJointCount) break;
  }
  if (out.empty()) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "fingertip \"%s\" has no sensor joint of its own (every joint moving it also moves "
        "the other fingertips)",
        composed.spec.fingertips[thumb].name));
  }
  return out;
}

absl::StatusOr<LoopClosureResult> FitLoopClosure(const HandKinematics& kin,
                                                 const std::vector<SessionData>& sessions,
                                                 const LoopClosureOptions& options,
                                                 std::vector<JointCalibration>* calibration) {
  CALIB_CHECK(calibration != nullptr) << "FitLoopClosure needs a calibration to correct";
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  const ComposedModel& composed = kin.composed();
  const RobotSpec& spec = composed.spec;
  const int num_sensors = composed.num_sensors();
  if (calibration->size() != static_cast<size_t>(num_sensors)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("calibration has %d joints, the robot config %d sensors",
                        calibration->size(), num_sensors));
  }

  // The loop sessions, resampled.
  std::vector<SessionWork> work;
  for (const SessionData& s : sessions) {
    if (s.kind != SessionKind::kLoopClosure) continue;
    absl::StatusOr<LoopFrames> frames =
        ResampleLoopFrames(kin, s, options.clock_offset_s, options.max_frames_per_session);
    if (!frames.ok()) return frames.status();
    SessionWork w;
    w.session = &s;
    w.frames = *std::move(frames);
    work.push_back(std::move(w));
  }
  if (work.empty()) {
    return absl::InvalidArgumentError(
        absl::StrFormat("none of the %d sessions is a LOOP_CLOSURE session", sessions.size()));
  }

  // The base joints.
  std::vector<int> base;
  if (options.base_joints.empty()) {
    const int thumb = work[0].frames.thumb;
    std::vector<int> others;
    for (const SessionWork& w : work) {
      if (w.frames.thumb != thumb) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "automatic base_joints: sessions %s and %s hold different thumb fingertips (\"%s\", "
            "\"%s\"); name the base joints",
            work[0].session->id, w.session->id, spec.fingertips[thumb].name,
            spec.fingertips[w.frames.thumb].name));
      }
      others.push_back(w.frames.finger);
    }
    absl::StatusOr<std::vector<int>> automatic = AutomaticBaseJoints(kin, thumb, others);
    if (!automatic.ok()) return automatic.status();
    base = *std::move(automatic);
  } else {
    for (size_t i = 0; i < options.base_joints.size(); ++i) {
      const int k = spec.SensorIndex(options.base_joints[i]);
      if (k < 0) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "LoopClosureOptions.base_joints[%d] = \"%s\": the robot config has no such sensor "
            "joint",
            i, options.base_joints[i]));
      }
      base.push_back(k);
    }
  }
  const size_t nb = base.size();

  // Fixed angles, base values, and which base joint can change which contact.
  std::vector<bool> identifiable(nb, false);
  int64_t total_frames = 0;
  const mjModel& m = composed.model.mj();
  for (SessionWork& w : work) {
    const LoopFrames& fr = w.frames;
    w.contact_m = spec.fingertips[fr.thumb].radius_m + spec.fingertips[fr.finger].radius_m;
    w.thumb_site = composed.fingertip_site_ids[fr.thumb];
    w.finger_site = composed.fingertip_site_ids[fr.finger];
    const Eigen::Index nf = static_cast<Eigen::Index>(fr.frames.size());
    w.q.resize(num_sensors, nf);
    for (int k = 0; k < num_sensors; ++k)
      w.q.row(k).setConstant(m.qpos0[composed.sensor_qpos_addresses[k]]);
    std::vector<int> slot(num_sensors, -1);
    for (size_t c = 0; c < fr.joints.size(); ++c) slot[fr.joints[c]] = static_cast<int>(c);
    for (size_t c = 0; c < fr.joints.size(); ++c) {
      const JointCalibration& cal = (*calibration)[fr.joints[c]];
      for (Eigen::Index f = 0; f < nf; ++f)
        w.q(fr.joints[c], f) = cal.AngleRadFromRaw(fr.Raw(f, c));
    }
    w.base = Eigen::MatrixXd::Zero(static_cast<Eigen::Index>(nb), nf);
    const std::vector<int>& tj = kin.fingertip_joints(fr.thumb);
    const std::vector<int>& fj = kin.fingertip_joints(fr.finger);
    for (size_t p = 0; p < nb; ++p) {
      w.moves_thumb.push_back(std::binary_search(tj.begin(), tj.end(), base[p]));
      w.moves_finger.push_back(std::binary_search(fj.begin(), fj.end(), base[p]));
      // Moving both tips moves them rigidly together: no distance change.
      if (w.moves_thumb[p] != w.moves_finger[p]) identifiable[p] = true;
      if (slot[base[p]] < 0) continue;  // moves neither tip: never read
      JointCalibration uncorrected = (*calibration)[base[p]];
      uncorrected.SetCorrection(0, 1);
      for (Eigen::Index f = 0; f < nf; ++f) {
        w.base(static_cast<Eigen::Index>(p), f) =
            uncorrected.AngleRadFromRaw(fr.Raw(f, static_cast<size_t>(slot[base[p]])));
      }
    }
    total_frames += nf;
  }
  for (size_t p = 0; p < nb; ++p) {
    if (!identifiable[p]) {
      return absl::FailedPreconditionError(absl::StrFormat(
          "base joint %s moves neither or both fingertips of every loop session, so no contact "
          "distance depends on it",
          kin.joint_name(base[p])));
    }
  }
  if (total_frames < options.min_frames) {
    return absl::FailedPreconditionError(
        absl::StrFormat("%d frames over %d loop sessions, fewer than min_frames = %d", total_frames,
                        work.size(), options.min_frames));
  }

  absl::StatusOr<MjDataPtr> data = composed.model.MakeData();
  if (!data.ok()) return data.status();
  Problem problem(kin, std::move(work), base, options, *std::move(data));
  const int n = problem.num_unknowns();

  LoopClosureResult result;
  Eigen::VectorXd theta(n);
  for (size_t p = 0; p < nb; ++p) {
    LoopClosureJoint j;
    j.joint = base[p];
    j.name = kin.joint_name(base[p]);
    j.start_offset_rad = (*calibration)[base[p]].correction_offset_rad();
    j.start_gain = (*calibration)[base[p]].correction_gain();
    theta[2 * p] = j.start_offset_rad;
    theta[2 * p + 1] = j.start_gain;
    result.joints.push_back(j);
  }

  Evaluation e = problem.Evaluate(theta);
  const std::vector<double> before_sum_sq = e.sum_sq_m2;
  {
    const auto eig = ScaledEigen(e.hessian);
    const Eigen::VectorXd& ev = eig.eigenvalues();
    if (!(ev[0] > kSingularRatio * ev[n - 1])) {
      return absl::FailedPreconditionError(absl::StrFormat(
          "singular loop-closure problem: direction %s (joints %s) is not determined by the "
          "loop sessions (scaled eigenvalue ratio %.2g)",
          problem.Direction(eig.eigenvectors().col(0)), problem.Joints(eig.eigenvectors().col(0)),
          ev[0] / ev[n - 1]));
    }
  }

  // Levenberg-Marquardt on the IRLS normal equations.
  double lambda = 1e-4;
  for (int it = 0; it < options.max_iterations; ++it) {
    result.iterations = it + 1;
    Eigen::MatrixXd a = e.hessian;
    a.diagonal() += lambda * e.hessian.diagonal();
    const Eigen::VectorXd step = a.ldlt().solve(-e.gradient);
    // The start was checked non-singular, but the data (a huge or non-finite
    // residual reaching the normal equations) can still make the solve blow
    // up: that is the job's failure, not a broken invariant.
    if (!step.allFinite()) {
      return absl::FailedPreconditionError(absl::StrFormat(
          "loop-closure fit: the Levenberg-Marquardt step is not finite at iteration %d "
          "(cost %.6g; non-finite or extreme residuals in the loop sessions)",
          it + 1, e.cost));
    }
    const double largest = step.cwiseAbs().maxCoeff();
    Evaluation trial = problem.Evaluate(theta + step);
    if (trial.cost <= e.cost) {
      theta += step;
      e = std::move(trial);
      lambda = std::max(lambda / 3, 1e-12);
    } else {
      lambda *= 4;
    }
    if (largest < options.tolerance) {
      result.converged = true;
      break;
    }
  }

  // Report at the solution (a rejected last trial left its angles in the
  // work matrices: evaluate once more).
  e = problem.Evaluate(theta);
  const auto eig = ScaledEigen(e.hessian_data);
  const Eigen::VectorXd& ev = eig.eigenvalues();
  result.normal_eigenvalues.assign(ev.data(), ev.data() + n);
  result.normal_condition = ev[0] > 0 ? ev[n - 1] / ev[0] : std::numeric_limits<double>::infinity();
  const std::string weakest = problem.Direction(eig.eigenvectors().col(0));
  const std::vector<SessionWork>& done = problem.work();
  if (done.size() == 1) {
    result.warnings.push_back(absl::StrFormat(
        "single_loop: only session %s (%s-%s); one contact distance per frame lets the base "
        "joints trade against each other; weakest direction %s (scaled eigenvalue ratio %.2g)",
        done[0].session->id, done[0].session->loop_fingertips[0],
        done[0].session->loop_fingertips[1], weakest, ev[0] / ev[n - 1]));
  }
  for (int i = 0; i < n; ++i) {
    if (ev[i] >= options.weak_direction_ratio * ev[n - 1]) break;
    result.warnings.push_back(absl::StrFormat(
        "weakly_determined: %s (scaled eigenvalue ratio %.2g < %g)%s",
        problem.Direction(eig.eigenvectors().col(i)), ev[i] / ev[n - 1],
        options.weak_direction_ratio,
        std::isfinite(options.gain_prior_sigma) ? "; the gain prior holds its gains near 1" : ""));
  }
  if (!result.converged) {
    result.warnings.push_back(
        absl::StrFormat("not_converged: max_iterations = %d reached", options.max_iterations));
  }
  for (size_t p = 0; p < nb; ++p) {
    LoopClosureJoint& j = result.joints[p];
    j.offset_rad = theta[2 * p];
    j.gain = theta[2 * p + 1];
    double lo = std::numeric_limits<double>::infinity(), hi = -lo;
    for (const SessionWork& w : done) {
      if (!w.moves_thumb[p] && !w.moves_finger[p]) continue;
      lo = std::min(lo, w.q.row(j.joint).minCoeff());
      hi = std::max(hi, w.q.row(j.joint).maxCoeff());
    }
    const double range = kin.upper(j.joint) - kin.lower(j.joint);
    if (std::isfinite(range) && range > 0 && hi >= lo) {
      const double covered = std::min(hi, kin.upper(j.joint)) - std::max(lo, kin.lower(j.joint));
      j.covered_range_fraction = std::clamp(covered / range, 0.0, 1.0);
      if (j.covered_range_fraction < kLowCoverageFraction) {
        result.warnings.push_back(absl::StrFormat(
            "low_coverage: %s: the loop sessions span %.2f of its range; its gain is "
            "extrapolated beyond",
            j.name, j.covered_range_fraction));
      }
    }
  }
  for (size_t i = 0; i < done.size(); ++i) {
    const SessionWork& w = done[i];
    const double frames = static_cast<double>(w.frames.frames.size());
    result.sessions.push_back(
        {w.session->id, w.session->loop_fingertips[0], w.session->loop_fingertips[1],
         static_cast<int64_t>(w.frames.frames.size()), std::sqrt(before_sum_sq[i] / frames),
         std::sqrt(e.sum_sq_m2[i] / frames)});
  }
  for (const LoopClosureJoint& j : result.joints) {
    (*calibration)[j.joint].SetCorrection(j.offset_rad, j.gain);
  }
  return result;
}

}  // namespace calib::pipeline
