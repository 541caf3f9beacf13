// Simulated joint motion for the session simulator: smooth trajectories of
// every sensor joint, evaluable at any time.
//
// The mocap (480 Hz) and sensor (1 kHz) streams sample the same motion on
// their own clocks, so a trajectory is a continuous function of time, not a
// table of frames.
//
// GenerateTrackingMotion builds the TRACKING session's motion: each joint
// moves through a schedule of waypoints joined by minimum-jerk segments
// (zero velocity and acceleration at each waypoint, so the motion is C2 and
// never overshoots a waypoint, hence never leaves the joint's range). The
// schedule mixes slow sweeps, fast segments, ordinary moves, short pauses and
// dwells resting at the joint's stops, and visits both stops of every joint.
// Shadow's coupled joints (<F>J1 <= <F>J2 for FF, MF, RF, LF: one tendon
// drives both, the driver reports the sum, but each has its own sensor)
// share one waypoint schedule whose waypoints all satisfy J1 <= J2; because
// both use the same segment timing, every point in between does too.
//
// Example:
//   MotionOptions options;  // 600 s reference session
//   absl::StatusOr<JointTrajectory> motion = GenerateTrackingMotion(composed, options, 7);
//   Eigen::VectorXd q = motion->AnglesAt(12.3456);  // spec.sensors order, rad
#ifndef CALIB_CALIB_SIM_MOTION_H_
#define CALIB_CALIB_SIM_MOTION_H_

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "calib/compose.h"

namespace calib::sim {

// A smooth joint-space trajectory over [0, duration_s()] for the sensor
// joints of one robot (spec.sensors order). Outside that interval it holds
// the end values (zero velocity). Immutable and cheap to evaluate
// (O(log n) per joint); safe to share between threads.
class JointTrajectory {
 public:
  // One joint's waypoints: times strictly increasing, joined by
  // minimum-jerk segments.
  struct Waypoints {
    std::vector<double> time_s;
    std::vector<double> angle_rad;
  };

  // A trajectory from per-joint waypoints (minimum-jerk between them).
  static JointTrajectory FromWaypoints(std::vector<std::string> joint_names,
                                       std::vector<Waypoints> joints, double duration_s);

  // A trajectory from samples at a uniform rate (column k at t = k /
  // rate_hz), interpolated by monotone piecewise-cubic Hermite (PCHIP): C1,
  // and never outside the range of neighbouring samples, so limits that the
  // samples respect hold in between. `coupled` lists (j1, j2) index pairs for
  // which J1 <= J2 is re-imposed after interpolation.
  static JointTrajectory FromSamples(std::vector<std::string> joint_names,
                                     Eigen::MatrixXd samples_rad, double rate_hz,
                                     std::vector<std::pair<int, int>> coupled);

  JointTrajectory() = default;

  int num_joints() const { return static_cast<int>(joint_names_.size()); }
  double duration_s() const { return duration_s_; }
  const std::vector<std::string>& joint_names() const { return joint_names_; }

  // Joint angles (rad) at time t_s; `out` is resized to num_joints().
  void AnglesAt(double t_s, Eigen::VectorXd* out) const;
  Eigen::VectorXd AnglesAt(double t_s) const;
  // Joint velocities (rad/s) at time t_s.
  void VelocitiesAt(double t_s, Eigen::VectorXd* out) const;
  Eigen::VectorXd VelocitiesAt(double t_s) const;

 private:
  enum class Kind { kWaypoints, kSamples };
  double SampleAngle(int joint, double t_s) const;
  double SampleVelocity(int joint, double t_s) const;

  Kind kind_ = Kind::kWaypoints;
  std::vector<std::string> joint_names_;
  double duration_s_ = 0;
  std::vector<Waypoints> waypoints_;
  // kSamples: samples_ (joints x n), PCHIP slopes_ (rad/s), rate_hz_.
  Eigen::MatrixXd samples_;
  Eigen::MatrixXd slopes_;
  double rate_hz_ = 0;
  std::vector<std::pair<int, int>> coupled_;
};

struct MotionOptions {
  // Session length. Default: the 10-minute reference session.
  double duration_s = 600;
  // Target fraction of each joint's time spent resting at one of its stops.
  double dwell_fraction = 0.15;
  // Length of one dwell at a stop, drawn uniformly from [min, max].
  double dwell_min_s = 1.0;
  double dwell_max_s = 4.0;
  // Target fraction of each joint's moves that are fast segments (peak speed
  // drawn from [0.6, 1] x max_speed_rad_s).
  double fast_segment_fraction = 0.15;
  // Upper bound on every joint's speed at every instant.
  double max_speed_rad_s = 4.0;
  // Peak speed of a slow sweep across (most of) the range.
  double slow_speed_rad_s = 0.25;
  // Shortest segment: bounds accelerations of small fast moves.
  double min_segment_s = 0.15;
  // Keep <F>J1 <= <F>J2 for F in FF, MF, RF, LF (optionally with a ROS
  // prefix such as rh_) when both are sensor joints. Shadow's thumb and wrist
  // are not coupled.
  bool couple_j1_j2 = true;

  // OK, or INVALID_ARGUMENT naming the field, its value and the rule, e.g.
  // "MotionOptions.dwell_fraction = 1.5: must be in [0, 0.8]".
  absl::Status Validate() const;
};

// The (J1, J2) sensor-index pairs MotionOptions::couple_j1_j2 couples, for
// the sensors of `spec` (spec.sensors order).
std::vector<std::pair<int, int>> CoupledJointPairs(const RobotSpec& spec);

// The TRACKING motion of every sensor joint of `composed` (spec.sensors
// order), deterministic for (options, seed). Every joint reaches both of its
// limits (exactly, while dwelling) and never exceeds them.
// Errors: INVALID_ARGUMENT if options are invalid or a sensor joint is not a
// limited hinge or slide joint.
absl::StatusOr<JointTrajectory> GenerateTrackingMotion(const ComposedModel& composed,
                                                       const MotionOptions& options, uint64_t seed);

}  // namespace calib::sim

#endif  // CALIB_CALIB_SIM_MOTION_H_
