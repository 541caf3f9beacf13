// The simulated manual (jig) calibration: the Shadow-style table a technician
// would produce for this hand, with the jig placement errors a real one has.
//
// Purpose: the engine starts from the manual calibration (q0) and its
// validation compares the new calibration against it, so the simulator must
// hand it a table that is plausibly wrong by the right amount: a few degrees,
// worse on the thumb (its hardware makes jigs hard to seat; paper IV).
//
// Procedure per joint: nominal jig angles are the multiples of the first step
// in JigOptions::steps_deg that gives >= preferred_points angles inside the
// joint range (so 0/22.5/45/67.5/90 on flexion, -20/-10/0/10/20 on
// abduction), thinned to max_points; with fewer, the step giving the most
// points (>= min_points) wins. The joint actually sits at nominal + e,
// e ~ N(0, sigma) (finger or thumb sigma), clamped to the joint range (a jig
// at a hard stop cannot push past it). The raw recorded is the rounded mean
// of samples_per_point noisy readings at that true angle (no spikes: a
// technician would retake one). The row written is {raw, nominal angle}.
//
// Contract: tables come in increasing nominal angle with strictly monotonic
// raw (a draw that would bring two true angles within a tenth of the grid
// step, or reorder the raws, is redrawn, at most 100 times, then shrunk), so
// they pass RobotSpec validation. Deterministic
// per seed; joint j draws from stream "jig/<joint>" only.
//
// Example:
//   auto jig = calib::sim::SimulateJigCalibration(sensors, {}, seed);
//   calib::sim::ApplyJigCalibration(*jig, &spec);  // spec.sensors[i].manual_calibration
#ifndef CALIB_CALIB_SIM_JIG_H_
#define CALIB_CALIB_SIM_JIG_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "calib/robot_spec.h"
#include "calib/sim/sensors.h"

namespace calib::sim {

struct JigOptions {
  // Placement error, 1 sigma, degrees: fingers, wrist and thumb. A joint is a
  // thumb joint when its name starts with "TH" (case-insensitive).
  double finger_placement_sigma_deg = 2.0;
  double thumb_placement_sigma_deg = 5.0;
  // Candidate jig grid steps, tried in order (see the file comment).
  std::vector<double> steps_deg = {22.5, 15.0, 10.0, 5.0};
  int min_points = 3;
  int preferred_points = 4;
  int max_points = 5;
  // Readings averaged per jig point.
  int samples_per_point = 16;
  // Clamp the true angle to the joint range (hard stops).
  bool clamp_to_range = true;

  // OK, or InvalidArgument naming the field, its value and the rule.
  absl::Status Validate() const;
};

// One joint's jig calibration, with the truth behind it.
struct JigCalibration {
  std::string joint;
  // The table as the robot config stores it: {raw, nominal angle_deg}.
  std::vector<CalibrationPoint> table;
  // Per row: where the joint really was, degrees.
  std::vector<double> true_angle_deg;
  // Per row: table angle minus the true curve's angle at the table's raw,
  // degrees: the error the table carries (placement error plus reading noise).
  std::vector<double> error_deg;
};

// One entry per sensor, in the sensors' order.
absl::StatusOr<std::vector<JigCalibration>> SimulateJigCalibration(
    const std::vector<TrueSensor>& sensors, const JigOptions& options, uint64_t seed);

// Writes each table into spec->sensors[k].manual_calibration for the sensor of
// the same joint. NotFound naming the joint if the spec lacks one.
absl::Status ApplyJigCalibration(const std::vector<JigCalibration>& jig, RobotSpec* spec);

// The nominal jig angles (degrees) the procedure uses for a joint range.
std::vector<double> JigAnglesDeg(const JointInterval& range, const JigOptions& options);

}  // namespace calib::sim

#endif  // CALIB_CALIB_SIM_JIG_H_
