#include "calib/sim/loop_closure.h"

#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <cmath>
#include <functional>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "calib/sim/rng.h"

namespace calib::sim {
namespace {

constexpr double kTwoPi = 6.283185307179586;
// How much more a finger joint costs to move than a thumb joint: the finger
// follows its target, the thumb does the work of holding the contact.
constexpr double kFingerWeight = 30;
// Solver stops: residual (m) and iterations per sample.
constexpr double kSolveTolerance_m = 1e-8;
constexpr int kMaxIterations = 60;
// Largest contact error an attempt other than the last may reach (see
// attempt in GenerateLoopClosureMotion).
constexpr double kComfortableGap_m = 0.02e-3;
// Weight of the contact's tangential error relative to its distance error.
constexpr double kTangentialWeight = 0.1;
// Scale of the joint-limit weighting (dimensionless; see Solve).
constexpr double kLimitWeightGain = 0.05;
// Peak speed at which the thumb's redundancy steers a joint off its stop.
constexpr double kLimitAvoidance_rad_s = 0.6;

absl::Status FieldError(const char* field, double value, const char* rule) {
  return absl::InvalidArgumentError(
      absl::StrCat("LoopClosureOptions.", field, " = ", value, ": ", rule));
}

// A smooth random signal in [-1, 1]: three sinusoids with random periods and
// phases and weights summing to one.
class SmoothNoise {
 public:
  SmoothNoise(std::mt19937_64& rng, double min_period_s, double max_period_s) {
    double total = 0;
    for (Term& term : terms_) {
      term.omega = kTwoPi / Uniform(rng, min_period_s, max_period_s);
      term.phase = Uniform(rng, 0, kTwoPi);
      term.weight = Uniform(rng, 0.3, 1.0);
      total += term.weight;
    }
    for (Term& term : terms_) term.weight /= total;
  }
  double operator()(double t_s) const {
    double value = 0;
    for (const Term& term : terms_) value += term.weight * std::sin(term.omega * t_s + term.phase);
    return value;
  }

 private:
  struct Term {
    double omega = 0, phase = 0, weight = 0;
  };
  std::array<Term, 3> terms_;
};

// Damped least squares for the contact: moves the solved joints so that
// thumb_site = finger_site + offset, with minimal weighted joint motion and
// an active set for joint limits.
class ContactSolver {
 public:
  // `offset` gives the wanted thumb-minus-finger vector from the current
  // kinematics (data after mj_kinematics).
  using OffsetFn = std::function<Eigen::Vector3d(const mjData&)>;

  ContactSolver(const ComposedModel& c, int thumb_site, int finger_site, std::vector<int> solved,
                std::vector<double> weights, mjData* data)
      : c_(c),
        m_(c.model.mj()),
        thumb_site_(thumb_site),
        finger_site_(finger_site),
        solved_(std::move(solved)),
        weights_(std::move(weights)),
        data_(data),
        jac_thumb_(3, m_.nv),
        jac_finger_(3, m_.nv) {
    for (int s : solved_) {
      const JointRange r = c.model.GetJointRange(c.sensor_joint_ids[s]);
      lo_.push_back(r.lower);
      hi_.push_back(r.upper);
      dof_.push_back(m_.jnt_dofadr[c.sensor_joint_ids[s]]);
    }
  }

  void set_weights(std::vector<double> weights) { weights_ = std::move(weights); }

  // Moves the solved joints by `desired` (one entry per solved joint)
  // projected onto the weighted null space of the contact Jacobian at *q, so
  // the contact holds to first order; used to steer the redundant thumb away
  // from its stops instead of letting it run into them.
  void NullSpaceStep(Eigen::VectorXd* q, const Eigen::VectorXd& desired, const OffsetFn& offset) {
    Residual(*q, offset);
    Jacobian();
    const int n = static_cast<int>(solved_.size());
    Eigen::MatrixXd jw(3, n);
    for (int k = 0; k < n; ++k) jw.col(k) = jac_.col(k) / weights_[k];
    const Eigen::Matrix3d a = jw * jac_.transpose() + 1e-9 * Eigen::Matrix3d::Identity();
    const Eigen::VectorXd step = desired - jw.transpose() * a.ldlt().solve(jac_ * desired);
    for (int k = 0; k < n; ++k) {
      (*q)[solved_[k]] = std::clamp((*q)[solved_[k]] + step[k], lo_[k], hi_[k]);
    }
  }

  // Solves in place; returns the final residual norm (m).
  double Solve(Eigen::VectorXd* q, const OffsetFn& offset) {
    Eigen::Vector3d e = Residual(*q, offset);
    double mu = 1e-7;
    const int n = static_cast<int>(solved_.size());
    for (int iteration = 0; iteration < kMaxIterations && e.norm() > kSolveTolerance_m;
         ++iteration) {
      Jacobian();
      // Weighted least norm (Chan & Dubey): a joint's weight grows with the
      // gradient of a barrier on its range, so the solver leans on it less
      // as it nears a stop and it slows down smoothly instead of hitting it.
      std::vector<double> w(n);
      for (int k = 0; k < n; ++k) {
        const double qk = (*q)[solved_[k]], range = hi_[k] - lo_[k];
        const double d_lo = std::max(qk - lo_[k], 1e-3 * range);
        const double d_hi = std::max(hi_[k] - qk, 1e-3 * range);
        const double gradient =
            range * range * std::abs(2 * qk - hi_[k] - lo_[k]) / (4 * d_lo * d_lo * d_hi * d_hi);
        w[k] = weights_[k] * (1 + kLimitWeightGain * gradient * range);
      }
      std::vector<bool> free(n, true);
      Eigen::VectorXd step;
      for (int pass = 0; pass <= n; ++pass) {
        // dq = -W^-1 J^T (J W^-1 J^T + mu I)^-1 e over the free joints.
        Eigen::MatrixXd jw(3, n);
        for (int k = 0; k < n; ++k)
          jw.col(k) = free[k] ? Eigen::Vector3d(jac_.col(k) / w[k]) : Eigen::Vector3d::Zero();
        const Eigen::Matrix3d a = jw * jac_.transpose() + mu * Eigen::Matrix3d::Identity();
        step = -jw.transpose() * a.ldlt().solve(e);
        bool clamped = false;
        for (int k = 0; k < n; ++k) {
          const double v = (*q)[solved_[k]] + step[k];
          if (free[k] && (v < lo_[k] || v > hi_[k])) {
            free[k] = false;  // pushing into its stop: hold it there
            clamped = true;
          }
        }
        if (!clamped) break;
      }
      Eigen::VectorXd trial = *q;
      for (int k = 0; k < n; ++k) {
        trial[solved_[k]] = std::clamp((*q)[solved_[k]] + step[k], lo_[k], hi_[k]);
      }
      const Eigen::Vector3d e_trial = Residual(trial, offset);
      if (e_trial.norm() < e.norm()) {
        *q = trial;
        e = e_trial;
        mu = std::max(mu / 3, 1e-12);
      } else {
        mu *= 10;
        Residual(*q, offset);  // restore data_ to *q for the next Jacobian
        if (mu > 1) break;
      }
    }
    return e.norm();
  }

 private:
  // The residual with its tangential part scaled down: along the line
  // between the tip centres it is the contact distance error, which must
  // vanish; across it, where the contact sits on the spheres, which may give
  // way when the pair cannot follow the wanted contact normal exactly.
  Eigen::Vector3d Residual(const Eigen::VectorXd& q, const OffsetFn& offset) {
    c_.SetPose(q, data_);
    const Eigen::Vector3d between = Site(thumb_site_) - Site(finger_site_);
    const Eigen::Vector3d u = between.normalized();
    scale_ =
        u * u.transpose() + kTangentialWeight * (Eigen::Matrix3d::Identity() - u * u.transpose());
    return scale_ * (between - offset(*data_));
  }
  Eigen::Vector3d Site(int id) const {
    return Eigen::Map<const Eigen::Vector3d>(data_->site_xpos + 3 * id);
  }

  // d(thumb - finger)/dq over the solved joints; the offset's own dependence
  // on q is left out (it is recomputed every iteration).
  void Jacobian() {
    mj_comPos(&m_, data_);
    mj_jacSite(&m_, data_, jac_thumb_.data(), nullptr, thumb_site_);
    mj_jacSite(&m_, data_, jac_finger_.data(), nullptr, finger_site_);
    jac_.resize(3, static_cast<Eigen::Index>(solved_.size()));
    for (size_t k = 0; k < solved_.size(); ++k) {
      jac_.col(static_cast<Eigen::Index>(k)) =
          scale_ * (jac_thumb_.col(dof_[k]) - jac_finger_.col(dof_[k]));
    }
  }

  const ComposedModel& c_;
  const mjModel& m_;
  int thumb_site_, finger_site_;
  std::vector<int> solved_;
  std::vector<double> weights_, lo_, hi_;
  std::vector<int> dof_;
  mjData* data_;
  // MuJoCo writes row-major 3 x nv Jacobians.
  Eigen::Matrix<double, 3, Eigen::Dynamic, Eigen::RowMajor> jac_thumb_, jac_finger_;
  Eigen::Matrix3Xd jac_;
  Eigen::Matrix3d scale_ = Eigen::Matrix3d::Identity();  // of the last Residual
};

// `normal` (a unit vector) turned by the rotation vector `tilt`, which is
// perpendicular to it: through |tilt| radians toward tilt's direction.
Eigen::Vector3d Tilted(const Eigen::Vector3d& normal, const Eigen::Vector3d& tilt) {
  const double angle = tilt.norm();
  if (angle == 0) return normal;
  return (normal * std::cos(angle) + tilt * (std::sin(angle) / angle)).normalized();
}

// Whether body `ancestor` is `body` or one of its ancestors.
bool IsAncestor(const mjModel& m, int ancestor, int body) {
  for (int b = body; b > 0; b = m.body_parentid[b]) {
    if (b == ancestor) return true;
  }
  return ancestor == 0;
}

}  // namespace

absl::Status LoopClosureOptions::Validate() const {
  if (!(duration_s > 0 && duration_s <= 1e5))
    return FieldError("duration_s", duration_s, "must be in (0, 1e5]");
  if (!(sample_rate_hz >= 10 && sample_rate_hz <= 2000)) {
    return FieldError("sample_rate_hz", sample_rate_hz, "must be in [10, 2000]");
  }
  if (!(contact_tolerance_m > 0 && contact_tolerance_m <= 0.01)) {
    return FieldError("contact_tolerance_m", contact_tolerance_m, "must be in (0, 0.01]");
  }
  if (!(finger_amplitude_fraction >= 0 && finger_amplitude_fraction <= 0.5)) {
    return FieldError("finger_amplitude_fraction", finger_amplitude_fraction,
                      "must be in [0, 0.5]");
  }
  if (!(normal_cone_rad >= 0 && normal_cone_rad <= 1.2)) {
    return FieldError("normal_cone_rad", normal_cone_rad, "must be in [0, 1.2]");
  }
  if (!(min_period_s > 0)) return FieldError("min_period_s", min_period_s, "must be > 0");
  if (!(max_period_s >= min_period_s))
    return FieldError("max_period_s", max_period_s, "must be >= min_period_s");
  if (!(wrist_amplitude_fraction >= 0 && wrist_amplitude_fraction <= 0.5)) {
    return FieldError("wrist_amplitude_fraction", wrist_amplitude_fraction, "must be in [0, 0.5]");
  }
  return absl::OkStatus();
}

double FingertipGap(const ComposedModel& composed, int thumb_index, int finger_index,
                    const Eigen::VectorXd& angles_rad, mjData* data) {
  composed.SetPose(angles_rad, data);
  const Eigen::Map<const Eigen::Vector3d> a(data->site_xpos +
                                            3 * composed.fingertip_site_ids[thumb_index]);
  const Eigen::Map<const Eigen::Vector3d> b(data->site_xpos +
                                            3 * composed.fingertip_site_ids[finger_index]);
  return (a - b).norm() - composed.spec.fingertips[thumb_index].radius_m -
         composed.spec.fingertips[finger_index].radius_m;
}

absl::StatusOr<LoopClosureMotion> GenerateLoopClosureMotion(const ComposedModel& composed,
                                                            absl::string_view thumb_tip,
                                                            absl::string_view finger_tip,
                                                            const LoopClosureOptions& options,
                                                            uint64_t seed) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  const RobotSpec& spec = composed.spec;
  const int ti = spec.FingertipIndex(std::string(thumb_tip));
  const int fi = spec.FingertipIndex(std::string(finger_tip));
  const std::string pair_name = absl::StrCat(thumb_tip, "-", finger_tip);
  if (ti < 0 || fi < 0 || ti == fi) {
    return absl::InvalidArgumentError(absl::StrCat(
        "loop closure ", pair_name, ": needs two different fingertips of the robot config"));
  }
  const mjModel& m = composed.model.mj();
  const int n = composed.num_sensors();
  const int thumb_body = composed.fingertip_body_ids[ti];
  const int finger_body = composed.fingertip_body_ids[fi];

  // Sort the sensor joints: the thumb's own chain, the finger's own chain,
  // shared (wrist), and the rest.
  std::vector<std::pair<int, int>> coupled = CoupledJointPairs(spec);
  std::vector<bool> is_coupled(n, false);
  for (const auto& [j1, j2] : coupled) is_coupled[j1] = is_coupled[j2] = true;
  std::vector<int> thumb_joints, finger_joints, shared_joints;
  for (int i = 0; i < n; ++i) {
    const int body = m.jnt_bodyid[composed.sensor_joint_ids[i]];
    const bool in_thumb = IsAncestor(m, body, thumb_body);
    const bool in_finger = IsAncestor(m, body, finger_body);
    if (in_thumb && in_finger)
      shared_joints.push_back(i);
    else if (in_thumb)
      thumb_joints.push_back(i);
    else if (in_finger)
      finger_joints.push_back(i);
  }
  if (thumb_joints.empty() || finger_joints.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "loop closure ", pair_name, ": each fingertip needs sensor joints of its own"));
  }
  // Solved: the thumb's and the finger's uncoupled joints (coupled J1/J2
  // follow their targets exactly, so the coupling holds).
  std::vector<int> solved;
  std::vector<double> weights;
  for (int i : thumb_joints) {
    if (is_coupled[i]) continue;
    solved.push_back(i);
    weights.push_back(1);
  }
  for (int i : finger_joints) {
    if (is_coupled[i]) continue;
    solved.push_back(i);
    weights.push_back(kFingerWeight);
  }

  Eigen::VectorXd lo(n), hi(n);
  for (int i = 0; i < n; ++i) {
    const JointRange r = composed.model.GetJointRange(composed.sensor_joint_ids[i]);
    lo[i] = r.limited ? r.lower : -M_PI;
    hi[i] = r.limited ? r.upper : M_PI;
  }
  auto at_fraction = [&](int i, double f) { return lo[i] + f * (hi[i] - lo[i]); };
  absl::StatusOr<MjDataPtr> data_or = composed.model.MakeData();
  if (!data_or.ok()) return data_or.status();
  mjData* data = data_or->get();
  const double contact_m = spec.fingertips[ti].radius_m + spec.fingertips[fi].radius_m;
  const int thumb_site = composed.fingertip_site_ids[ti];
  const int finger_site = composed.fingertip_site_ids[fi];
  ContactSolver solver(composed, thumb_site, finger_site, solved, weights, data);

  // 1. A pinch pose: from several starts (finger half flexed, thumb swung
  // toward the palm, turned by different amounts), the closest to its start.
  Eigen::VectorXd rest(n);
  for (int i = 0; i < n; ++i) rest[i] = std::clamp(0.0, lo[i], hi[i]);
  auto direction_offset = [&](const mjData& d) -> Eigen::Vector3d {
    const Eigen::Vector3d v = Eigen::Map<const Eigen::Vector3d>(d.site_xpos + 3 * thumb_site) -
                              Eigen::Map<const Eigen::Vector3d>(d.site_xpos + 3 * finger_site);
    return contact_m * v.normalized();
  };
  Eigen::VectorXd pinch;
  double best_cost = INFINITY, best_gap = INFINITY;
  for (double turn : {0.5, 0.65, 0.35, 0.8, 0.2, 0.95, 0.05}) {
    for (double flex : {0.45, 0.3, 0.6}) {
      Eigen::VectorXd q = rest;
      for (int i : finger_joints) q[i] = at_fraction(i, flex);
      for (const auto& [j1, j2] : coupled) q[j1] = std::min(q[j1], q[j2]);
      for (size_t k = 0; k < thumb_joints.size(); ++k) {
        q[thumb_joints[k]] = at_fraction(thumb_joints[k], k == 0 ? turn : 0.5);
      }
      const Eigen::VectorXd start = q;
      const double gap = solver.Solve(&q, direction_offset);
      best_gap = std::min(best_gap, gap);
      if (gap > 1e-6) continue;
      const double cost = (q - start).squaredNorm();
      if (cost < best_cost) {
        best_cost = cost;
        pinch = q;
      }
    }
  }
  if (pinch.size() == 0) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "loop closure %s: the fingertips cannot reach contact (closest approach leaves %.1f mm "
        "between the spheres)",
        pair_name, best_gap * 1e3));
  }

  // 2.-3. Smooth targets about the pinch pose, and the contact solved at
  // every sample, warm-started from the previous one. A motion the pair
  // cannot follow is retried tamer (smaller finger motion and normal cone):
  // smoothness matters more than amplitude.
  Eigen::MatrixXd out;
  double max_error = 0, sum_sq = 0;
  const int samples = static_cast<int>(std::ceil(options.duration_s * options.sample_rate_hz)) + 1;
  // An attempt must keep the contact far tighter than the bound, except the
  // last, tamest one: a motion that only just holds is one that scrapes the
  // edge of the thumb's reach.
  auto attempt = [&](double scale, double tolerance_m) -> absl::Status {
    // 2. Smooth targets about the pinch pose.
    std::mt19937_64 rng = MakeRng(seed, absl::StrCat("motion.loop/", pair_name));
    const double amplitude_fraction = scale * options.finger_amplitude_fraction;
    const double cone_rad = scale * options.normal_cone_rad;
    struct Target {
      int joint;
      double centre, amplitude;
      SmoothNoise noise;
    };
    std::vector<Target> targets;
    auto add_target = [&](int i, double fraction) {
      const double amplitude = fraction * (hi[i] - lo[i]);
      const double centre = std::clamp(pinch[i], lo[i] + amplitude, hi[i] - amplitude);
      targets.push_back(
          {i, centre, amplitude, SmoothNoise(rng, options.min_period_s, options.max_period_s)});
    };
    for (int i : finger_joints) add_target(i, amplitude_fraction);
    for (int i : shared_joints) add_target(i, options.wrist_amplitude_fraction);
    // The contact normal, in the finger tip body's frame.
    mjData& d = *data;
    composed.SetPose(pinch, data);
    Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> finger_rotation(d.xmat +
                                                                                   9 * finger_body);
    const Eigen::Vector3d normal0 = finger_rotation.transpose() * direction_offset(d).normalized();
    const Eigen::Vector3d axis_a = normal0.unitOrthogonal();
    const Eigen::Vector3d axis_b = normal0.cross(axis_a);
    SmoothNoise tilt_a(rng, options.min_period_s, options.max_period_s);
    SmoothNoise tilt_b(rng, options.min_period_s, options.max_period_s);

    // 3. Solve every sample, warm-started from the previous one.
    out.resize(n, samples);
    Eigen::VectorXd q = pinch, target_q = pinch, previous_target = pinch;
    max_error = 0;
    sum_sq = 0;
    for (int k = 0; k < samples; ++k) {
      const double t = k / options.sample_rate_hz;
      for (const Target& target : targets) {
        target_q[target.joint] = target.centre + target.amplitude * target.noise(t);
      }
      for (const auto& [j1, j2] : coupled) {
        if (!IsAncestor(m, m.jnt_bodyid[composed.sensor_joint_ids[j1]], finger_body)) continue;
        // J1 keeps its pinch share of the room J2 leaves it.
        const double room_pinch = std::min(hi[j1], pinch[j2]) - lo[j1];
        const double share = room_pinch > 0 ? (pinch[j1] - lo[j1]) / room_pinch : 0;
        target_q[j1] = lo[j1] + share * (std::min(hi[j1], target_q[j2]) - lo[j1]);
      }
      // Coupled and shared joints take their targets; the solved finger
      // joints keep their previous deviation from theirs.
      for (const Target& target : targets)
        q[target.joint] += target_q[target.joint] - previous_target[target.joint];
      for (int i = 0; i < n; ++i) {
        if (is_coupled[i]) q[i] = target_q[i];
        q[i] = std::clamp(q[i], lo[i], hi[i]);
      }
      previous_target = target_q;
      const double a = cone_rad * tilt_a(t) * M_SQRT1_2;
      const double b = cone_rad * tilt_b(t) * M_SQRT1_2;
      const Eigen::Vector3d normal_local = Tilted(normal0, axis_a * a + axis_b * b);
      const ContactSolver::OffsetFn offset = [&](const mjData& dd) -> Eigen::Vector3d {
        Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> r(dd.xmat + 9 * finger_body);
        return contact_m * (r * normal_local);
      };
      // Steer the solved joints away from their stops (within the outer
      // quarter of their range) through the contact's null space, then solve.
      Eigen::VectorXd away(static_cast<Eigen::Index>(solved.size()));
      for (size_t j = 0; j < solved.size(); ++j) {
        const int i = solved[j];
        const double margin = 0.25 * (hi[i] - lo[i]);
        const double push =
            std::max(0.0, lo[i] + margin - q[i]) - std::max(0.0, q[i] - (hi[i] - margin));
        away[static_cast<Eigen::Index>(j)] = kLimitAvoidance_rad_s / options.sample_rate_hz * push *
                                             std::abs(push) / (margin * margin);
      }
      if (k > 0) solver.NullSpaceStep(&q, away, offset);
      const double error = solver.Solve(&q, offset);
      // The distance error, not the 3-D one, is what the contact needs.
      double gap = std::abs(FingertipGap(composed, ti, fi, q, data));
      if (gap > tolerance_m) {
        // The thumb alone cannot hold it here: let the finger share the work
        // for this sample (warm-started, so the motion stays continuous).
        solver.set_weights(std::vector<double>(weights.size(), 1.0));
        solver.Solve(&q, offset);
        solver.set_weights(weights);
        gap = std::abs(FingertipGap(composed, ti, fi, q, data));
      }
      if (gap > tolerance_m || !std::isfinite(error)) {
        return absl::FailedPreconditionError(
            absl::StrFormat("loop closure %s: contact lost at t = %.2f s (fingertip gap %.3f mm > "
                            "%.3f mm); the pair "
                            "cannot follow this motion (try a smaller normal_cone_rad or "
                            "finger_amplitude_fraction)",
                            pair_name, t, gap * 1e3, options.contact_tolerance_m * 1e3));
      }
      max_error = std::max(max_error, gap);
      sum_sq += gap * gap;
      out.col(k) = q;
    }

    return absl::OkStatus();
  };
  absl::Status status;
  double used_scale = 1;
  constexpr double kScales[] = {1.0, 0.7, 0.5, 0.35, 0.25, 0.15};
  for (double scale : kScales) {
    used_scale = scale;
    const bool last = scale == kScales[std::size(kScales) - 1];
    status = attempt(scale, last ? options.contact_tolerance_m
                                 : std::min(options.contact_tolerance_m, kComfortableGap_m));
    if (status.ok()) break;
  }
  if (!status.ok()) return status;

  std::vector<std::string> names;
  for (const SensorSpec& s : spec.sensors) names.push_back(s.joint);
  LoopClosureMotion motion;
  motion.trajectory = JointTrajectory::FromSamples(std::move(names), std::move(out),
                                                   options.sample_rate_hz, std::move(coupled));
  motion.max_contact_error_m = max_error;
  motion.rms_contact_error_m = std::sqrt(sum_sq / samples);
  motion.motion_scale = used_scale;
  return motion;
}

}  // namespace calib::sim
