#include "calib/sim/motion.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "calib/check.h"
#include "calib/sim/rng.h"

namespace calib::sim {
namespace {

// Minimum-jerk profile on s in [0, 1]: 10s^3 - 15s^4 + 6s^5, and its
// derivative. Its peak slope (at s = 1/2) is 15/8, hence kPeakSlope.
double MinJerk(double s) { return s * s * s * (10 + s * (-15 + 6 * s)); }
double MinJerkSlope(double s) { return 30 * s * s * (1 - s) * (1 - s); }
constexpr double kPeakSlope = 1.875;

absl::Status FieldError(const char* field, double value, const char* rule) {
  return absl::InvalidArgumentError(
      absl::StrCat("MotionOptions.", field, " = ", value, ": ", rule));
}

}  // namespace

// ---------------------------------------------------------------------------
// JointTrajectory

JointTrajectory JointTrajectory::FromWaypoints(std::vector<std::string> joint_names,
                                               std::vector<Waypoints> joints, double duration_s) {
  CALIB_CHECK(joint_names.size() == joints.size());
  JointTrajectory t;
  t.kind_ = Kind::kWaypoints;
  t.joint_names_ = std::move(joint_names);
  t.waypoints_ = std::move(joints);
  t.duration_s_ = duration_s;
  return t;
}

JointTrajectory JointTrajectory::FromSamples(std::vector<std::string> joint_names,
                                             Eigen::MatrixXd samples_rad, double rate_hz,
                                             std::vector<std::pair<int, int>> coupled) {
  CALIB_CHECK(samples_rad.rows() == static_cast<Eigen::Index>(joint_names.size()));
  CALIB_CHECK(samples_rad.cols() >= 2 && rate_hz > 0);
  JointTrajectory t;
  t.kind_ = Kind::kSamples;
  t.joint_names_ = std::move(joint_names);
  t.rate_hz_ = rate_hz;
  t.duration_s_ = static_cast<double>(samples_rad.cols() - 1) / rate_hz;
  t.coupled_ = std::move(coupled);
  // Fritsch-Carlson slopes for uniform spacing: the harmonic mean of the two
  // neighbouring secants where they agree in sign, else 0. This keeps the
  // interpolant monotone between samples, so it never overshoots a limit.
  const Eigen::Index n = samples_rad.cols();
  t.slopes_.setZero(samples_rad.rows(), n);
  for (Eigen::Index j = 0; j < samples_rad.rows(); ++j) {
    for (Eigen::Index k = 0; k < n; ++k) {
      const double left = k > 0 ? (samples_rad(j, k) - samples_rad(j, k - 1)) * rate_hz : 0;
      const double right = k + 1 < n ? (samples_rad(j, k + 1) - samples_rad(j, k)) * rate_hz : 0;
      double m = 0;
      if (k == 0) {
        m = right;
      } else if (k + 1 == n) {
        m = left;
      } else if (left * right > 0) {
        m = 2 / (1 / left + 1 / right);
      }
      t.slopes_(j, k) = m;
    }
  }
  t.samples_ = std::move(samples_rad);
  return t;
}

double JointTrajectory::SampleAngle(int joint, double t_s) const {
  if (kind_ == Kind::kSamples) {
    const Eigen::Index n = samples_.cols();
    const double x = std::clamp(t_s * rate_hz_, 0.0, static_cast<double>(n - 1));
    const Eigen::Index k = std::min<Eigen::Index>(static_cast<Eigen::Index>(x), n - 2);
    const double s = x - static_cast<double>(k);
    const double h = 1 / rate_hz_;
    const double s2 = s * s, s3 = s2 * s;
    const double a = samples_(joint, k), b = samples_(joint, k + 1);
    const double value = (2 * s3 - 3 * s2 + 1) * a + (s3 - 2 * s2 + s) * h * slopes_(joint, k) +
                         (-2 * s3 + 3 * s2) * b + (s3 - s2) * h * slopes_(joint, k + 1);
    // PCHIP stays between its end samples; the clamp only removes rounding.
    return std::clamp(value, std::min(a, b), std::max(a, b));
  }
  const Waypoints& w = waypoints_[joint];
  if (w.time_s.empty()) return 0;
  if (t_s <= w.time_s.front()) return w.angle_rad.front();
  if (t_s >= w.time_s.back()) return w.angle_rad.back();
  const size_t k = std::upper_bound(w.time_s.begin(), w.time_s.end(), t_s) - w.time_s.begin() - 1;
  const double s = (t_s - w.time_s[k]) / (w.time_s[k + 1] - w.time_s[k]);
  const double a = w.angle_rad[k], b = w.angle_rad[k + 1];
  // Clamped so rounding never carries a move ending at a limit past it.
  return std::clamp(a + (b - a) * MinJerk(s), std::min(a, b), std::max(a, b));
}

double JointTrajectory::SampleVelocity(int joint, double t_s) const {
  if (kind_ == Kind::kSamples) {
    const Eigen::Index n = samples_.cols();
    const double x = t_s * rate_hz_;
    if (x < 0 || x > static_cast<double>(n - 1)) return 0;
    const Eigen::Index k = std::min<Eigen::Index>(static_cast<Eigen::Index>(x), n - 2);
    const double s = x - static_cast<double>(k);
    const double h = 1 / rate_hz_;
    const double s2 = s * s;
    return ((6 * s2 - 6 * s) * samples_(joint, k) + (3 * s2 - 4 * s + 1) * h * slopes_(joint, k) +
            (-6 * s2 + 6 * s) * samples_(joint, k + 1) +
            (3 * s2 - 2 * s) * h * slopes_(joint, k + 1)) /
           h;
  }
  const Waypoints& w = waypoints_[joint];
  if (w.time_s.empty() || t_s <= w.time_s.front() || t_s >= w.time_s.back()) return 0;
  const size_t k = std::upper_bound(w.time_s.begin(), w.time_s.end(), t_s) - w.time_s.begin() - 1;
  const double duration = w.time_s[k + 1] - w.time_s[k];
  const double s = (t_s - w.time_s[k]) / duration;
  return (w.angle_rad[k + 1] - w.angle_rad[k]) * MinJerkSlope(s) / duration;
}

void JointTrajectory::AnglesAt(double t_s, Eigen::VectorXd* out) const {
  out->resize(num_joints());
  for (int j = 0; j < num_joints(); ++j) (*out)[j] = SampleAngle(j, t_s);
  // Separately interpolated coupled joints can cross by rounding-sized
  // amounts where they run together; the coupling is a hard constraint.
  for (const auto& [j1, j2] : coupled_) (*out)[j1] = std::min((*out)[j1], (*out)[j2]);
}

Eigen::VectorXd JointTrajectory::AnglesAt(double t_s) const {
  Eigen::VectorXd out;
  AnglesAt(t_s, &out);
  return out;
}

void JointTrajectory::VelocitiesAt(double t_s, Eigen::VectorXd* out) const {
  out->resize(num_joints());
  for (int j = 0; j < num_joints(); ++j) (*out)[j] = SampleVelocity(j, t_s);
}

Eigen::VectorXd JointTrajectory::VelocitiesAt(double t_s) const {
  Eigen::VectorXd out;
  VelocitiesAt(t_s, &out);
  return out;
}

// ---------------------------------------------------------------------------
// Options

absl::Status MotionOptions::Validate() const {
  if (!(duration_s > 0 && duration_s <= 1e6)) {
    return FieldError("duration_s", duration_s, "must be in (0, 1e6]");
  }
  if (!(dwell_fraction >= 0 && dwell_fraction <= 0.8)) {
    return FieldError("dwell_fraction", dwell_fraction, "must be in [0, 0.8]");
  }
  if (!(dwell_min_s > 0)) return FieldError("dwell_min_s", dwell_min_s, "must be > 0");
  if (!(dwell_max_s >= dwell_min_s)) {
    return FieldError("dwell_max_s", dwell_max_s, "must be >= dwell_min_s");
  }
  if (!(fast_segment_fraction >= 0 && fast_segment_fraction <= 1)) {
    return FieldError("fast_segment_fraction", fast_segment_fraction, "must be in [0, 1]");
  }
  if (!(max_speed_rad_s > 0 && max_speed_rad_s <= 100)) {
    return FieldError("max_speed_rad_s", max_speed_rad_s, "must be in (0, 100]");
  }
  if (!(slow_speed_rad_s > 0 && slow_speed_rad_s <= max_speed_rad_s)) {
    return FieldError("slow_speed_rad_s", slow_speed_rad_s, "must be in (0, max_speed_rad_s]");
  }
  if (!(min_segment_s > 0 && min_segment_s <= 10)) {
    return FieldError("min_segment_s", min_segment_s, "must be in (0, 10]");
  }
  return absl::OkStatus();
}

std::vector<std::pair<int, int>> CoupledJointPairs(const RobotSpec& spec) {
  std::vector<std::pair<int, int>> pairs;
  for (size_t i = 0; i < spec.sensors.size(); ++i) {
    const std::string& name = spec.sensors[i].joint;
    for (const char* finger : {"FFJ1", "MFJ1", "RFJ1", "LFJ1"}) {
      // Also with a ROS side prefix (rh_FFJ1).
      if (!absl::EndsWith(name, finger)) continue;
      std::string j2 = name;
      j2.back() = '2';
      const int j2_index = spec.SensorIndex(j2);
      if (j2_index >= 0) pairs.emplace_back(static_cast<int>(i), j2_index);
    }
  }
  return pairs;
}

// ---------------------------------------------------------------------------
// Tracking motion

namespace {

struct Limits {
  double lo = 0;
  double hi = 0;
};

// One schedule: a single joint, or a coupled (J1, J2) pair moving on shared
// segment timing. Members: index 0 = the joint (or J1), 1 = J2.
class GroupScheduler {
 public:
  GroupScheduler(std::vector<Limits> limits, const MotionOptions& options, uint64_t seed)
      : limits_(std::move(limits)), options_(options), rng_(seed), waypoints_(limits_.size()) {
    // Start at rest, somewhere in the middle of the range (J1 <= J2 holds).
    std::vector<double> start = Draw();
    for (size_t m = 0; m < limits_.size(); ++m) {
      waypoints_[m].time_s.push_back(0);
      waypoints_[m].angle_rad.push_back(start[m]);
    }
    // The stops to visit, in a random order: both ends of each member.
    for (size_t m = 0; m < limits_.size(); ++m) {
      stops_.push_back({static_cast<int>(m), false});
      stops_.push_back({static_cast<int>(m), true});
    }
    // Fisher-Yates with rng.h's draws: std::shuffle's algorithm differs
    // between standard libraries, and the same seed must give the same motion.
    for (size_t i = stops_.size(); i > 1; --i) {
      std::swap(stops_[i - 1], stops_[static_cast<size_t>(UniformInt(rng_, 0, i - 1))]);
    }
  }

  std::vector<JointTrajectory::Waypoints> Run() {
    int moves = 0, fast_moves = 0;
    bool last_was_dwell = false;
    while (t_ < options_.duration_s) {
      const bool coverage_due = next_stop_ < stops_.size() && !last_was_dwell;
      const bool dwell_due = options_.dwell_fraction > 0 &&
                             dwell_time_s_ < options_.dwell_fraction * t_ && !last_was_dwell;
      last_was_dwell = false;
      if (coverage_due || dwell_due) {
        Dwell();
        last_was_dwell = true;
        continue;
      }
      ++moves;
      if (fast_moves < options_.fast_segment_fraction * moves) {
        ++fast_moves;
        MoveTo(DrawFar(0.3), options_.max_speed_rad_s * Uniform(rng_, 0.6, 1.0));
        continue;
      }
      const double u = Uniform01(rng_);
      if (u < 0.25) {
        MoveTo(DrawFar(0.6), options_.slow_speed_rad_s);  // slow sweep across the range
      } else if (u < 0.8) {
        MoveTo(Draw(), Uniform(rng_, options_.slow_speed_rad_s, 0.5 * options_.max_speed_rad_s));
      } else {
        Hold(Uniform(rng_, 0.2, 1.5));
      }
    }
    return std::move(waypoints_);
  }

 private:
  struct Stop {
    int member;
    bool upper;
  };

  double Current(int m) const { return waypoints_[m].angle_rad.back(); }
  bool IsPair() const { return limits_.size() == 2; }

  // A random feasible target. For a pair, J2 first (where J1 can still fit
  // below it), then J1 below J2.
  std::vector<double> Draw() {
    if (!IsPair()) return {Uniform(rng_, limits_[0].lo, limits_[0].hi)};
    const Limits& l1 = limits_[0];
    const Limits& l2 = limits_[1];
    const double j2 = Uniform(rng_, std::max(l2.lo, l1.lo), l2.hi);
    const double j1 = Uniform(rng_, l1.lo, std::min(l1.hi, j2));
    return {j1, j2};
  }

  // A random target at least `fraction` of the range away (for the member
  // that moves most), for fast segments and sweeps. Falls back to any target.
  std::vector<double> DrawFar(double fraction) {
    std::vector<double> best = Draw();
    for (int attempt = 0; attempt < 20; ++attempt) {
      std::vector<double> candidate = Draw();
      double far = 0;
      for (size_t m = 0; m < limits_.size(); ++m) {
        far = std::max(far, std::abs(candidate[m] - Current(static_cast<int>(m))) /
                                (limits_[m].hi - limits_[m].lo));
      }
      best = candidate;
      if (far >= fraction) break;
    }
    return best;
  }

  void Append(const std::vector<double>& target, double duration_s) {
    t_ += duration_s;
    for (size_t m = 0; m < limits_.size(); ++m) {
      waypoints_[m].time_s.push_back(t_);
      waypoints_[m].angle_rad.push_back(target[m]);
    }
  }

  void MoveTo(const std::vector<double>& target, double peak_speed_rad_s) {
    double largest = 0;
    for (size_t m = 0; m < limits_.size(); ++m) {
      largest = std::max(largest, std::abs(target[m] - Current(static_cast<int>(m))));
    }
    // Minimum jerk peaks at 15/8 of the mean speed.
    Append(target, std::max(options_.min_segment_s, kPeakSlope * largest / peak_speed_rad_s));
  }

  void Hold(double duration_s) {
    std::vector<double> here;
    for (size_t m = 0; m < limits_.size(); ++m) here.push_back(Current(static_cast<int>(m)));
    Append(here, duration_s);
  }

  // Moves to a stop (the next unvisited one, then at random) and rests there.
  void Dwell() {
    Stop stop = next_stop_ < stops_.size()
                    ? stops_[next_stop_++]
                    : stops_[static_cast<size_t>(UniformInt(rng_, 0, stops_.size() - 1))];
    std::vector<double> target = Draw();
    const int m = stop.member;
    target[m] = stop.upper ? limits_[m].hi : limits_[m].lo;
    if (IsPair()) {
      // Keep J1 <= J2: a J2 stop drags J1 below it, a J1 stop pushes J2 up.
      if (m == 1) target[0] = std::min(target[0], target[1]);
      if (m == 0) target[1] = std::max(target[1], target[0]);
      target[0] = std::max(target[0], limits_[0].lo);
    }
    MoveTo(target, Uniform(rng_, options_.slow_speed_rad_s, 0.5 * options_.max_speed_rad_s));
    const double rest_s = Uniform(rng_, options_.dwell_min_s, options_.dwell_max_s);
    Hold(rest_s);
    dwell_time_s_ += rest_s;
  }

  std::vector<Limits> limits_;
  const MotionOptions& options_;
  std::mt19937_64 rng_;
  std::vector<JointTrajectory::Waypoints> waypoints_;
  std::vector<Stop> stops_;
  size_t next_stop_ = 0;
  double t_ = 0;
  double dwell_time_s_ = 0;
};

}  // namespace

absl::StatusOr<JointTrajectory> GenerateTrackingMotion(const ComposedModel& composed,
                                                       const MotionOptions& options,
                                                       uint64_t seed) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  const RobotSpec& spec = composed.spec;
  const int n = composed.num_sensors();
  std::vector<Limits> limits(n);
  std::vector<std::string> names(n);
  for (int i = 0; i < n; ++i) {
    names[i] = spec.sensors[i].joint;
    const JointRange range = composed.model.GetJointRange(composed.sensor_joint_ids[i]);
    if (!range.limited || !(range.upper > range.lower)) {
      return absl::InvalidArgumentError(
          absl::StrCat("tracking motion: sensor joint \"", names[i],
                       "\" has no joint range in the MJCF; the motion covers each joint's range"));
    }
    limits[i] = {range.lower, range.upper};
  }
  std::vector<int> partner(n, -1);  // J1 -> its J2
  std::vector<bool> is_j2(n, false);
  if (options.couple_j1_j2) {
    for (const auto& [j1, j2] : CoupledJointPairs(spec)) {
      if (limits[j1].lo > limits[j2].hi) {
        return absl::InvalidArgumentError(
            absl::StrCat("tracking motion: ", names[j1], " <= ", names[j2],
                         " cannot hold: their ranges do not overlap"));
      }
      partner[j1] = j2;
      is_j2[j2] = true;
    }
  }
  std::vector<JointTrajectory::Waypoints> joints(n);
  for (int i = 0; i < n; ++i) {
    if (is_j2[i]) continue;  // scheduled with its J1
    const uint64_t group_seed = DeriveSeed(seed, absl::StrCat("motion.tracking/", names[i]));
    if (partner[i] < 0) {
      joints[i] = std::move(GroupScheduler({limits[i]}, options, group_seed).Run()[0]);
    } else {
      std::vector<JointTrajectory::Waypoints> pair =
          GroupScheduler({limits[i], limits[partner[i]]}, options, group_seed).Run();
      joints[i] = std::move(pair[0]);
      joints[partner[i]] = std::move(pair[1]);
    }
  }
  return JointTrajectory::FromWaypoints(std::move(names), std::move(joints), options.duration_s);
}

}  // namespace calib::sim
