// True joint sensors for the session simulator: the ground-truth map from a
// joint's true angle to the raw 12-bit count its driver reports.
//
// Purpose: calibration accuracy is measured against these curves, so they
// must be realistic and must NOT belong to the model family the calibration
// fits (docs/design.md, step 6): a potentiometer is affine; a Hall sensor is
//   raw = c + A * tanh((angle_deg - a0_deg) / w_deg) + b * (angle_deg - a0_deg)
// with A and b of one sign (strictly monotonic, S-shaped like the Hall tables
// in models/shadow_hand/robot.json). tanh is not a ratio of polynomials, so
// the paper's cubic-over-quadratic model can only approximate it.
//
// Contract:
//  - RawFromAngle is the noise-free, unquantised curve; AngleFromRaw is its
//    exact inverse (to 1e-9 deg) over the joint range widened by
//    kInverseMarginDeg; beyond that the end slopes extrapolate linearly.
//  - Read adds Gaussian noise and, rarely, a spike; rounds to the nearest
//    count and clamps to 0..4095 (12-bit ADC).
//  - MakeTrueSensors builds one sensor per spec sensor, in spec order. With
//    follow_spec_tables (default) each curve is fitted to the spec's manual
//    table and then perturbed (the jig table came from this hand, so the truth
//    lies near it, but not on it); otherwise the curve is drawn at random.
//  - Everything is deterministic for a seed; the streams are
//    "sensor.params/<joint>" and "sensor.noise/<joint>" (see rng.h).
//
// Example:
//   std::vector<calib::sim::JointInterval> ranges = ...;  // one per sensor
//   auto sensors = calib::sim::MakeTrueSensors(spec, ranges, {}, seed);
//   double raw = (*sensors)[3].RawFromAngle(0.5);
//   Eigen::Matrix<uint16_t, Eigen::Dynamic, Eigen::Dynamic> raw_counts;
//   calib::sim::SensorStreamTruth truth;
//   absl::Status s = calib::sim::SimulateSensorStream(*sensors, angles_rad, seed,
//                                                     &raw_counts, &truth);
#ifndef CALIB_CALIB_SIM_SENSORS_H_
#define CALIB_CALIB_SIM_SENSORS_H_

#include <Eigen/Core>
#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "calib/robot_spec.h"

namespace calib::sim {

inline constexpr int kRawMax = 4095;  // 12-bit ADC
// How far beyond the joint range AngleFromRaw inverts exactly.
inline constexpr double kInverseMarginDeg = 30.0;

// A joint's limits (from the MJCF: calib::Model::GetJointRange).
struct JointInterval {
  double lower_rad = 0;
  double upper_rad = 0;
};

struct TrueSensorOptions {
  // Potentiometer slope magnitude, counts per degree (Shadow: about 31), and
  // its relative spread between joints (1 sigma) when drawn at random.
  double pot_slope_counts_per_deg = 31.0;
  double pot_slope_rel_sigma = 0.05;
  // Hall: total swing of the curve over the joint range, in counts, when
  // drawn at random (uniform in [min, max]).
  double hall_swing_min_counts = 1000.0;
  double hall_swing_max_counts = 2200.0;
  // Hall: fraction of the swing carried by the linear term b (the rest is
  // the tanh); > 0 keeps the curve strictly monotonic beyond the tanh knee.
  double hall_linear_fraction = 0.15;

  // Fit each curve to the spec's manual table (when it has >= 2 points), then
  // perturb it: the truth differs from the table by an angle offset
  // (1 sigma, degrees) and a relative gain error (1 sigma).
  bool follow_spec_tables = true;
  double table_offset_sigma_deg = 1.5;
  double table_gain_rel_sigma = 0.02;

  // Keep the curve over the joint range at least this far inside 0..4095.
  double raw_margin_counts = 60.0;

  // Per-sample Gaussian noise, counts (1 sigma).
  double noise_counts = 1.5;
  // Spikes: probability per sample, and the jump size (uniform magnitude in
  // [min, max], random sign) before clamping.
  double spike_probability = 1e-4;
  double spike_min_counts = 300.0;
  double spike_max_counts = 2000.0;

  // Step of the dense truth table (TrueSensor::Table).
  double table_step_deg = 0.25;

  // OK, or InvalidArgument naming the field, its value and the rule.
  absl::Status Validate() const;
};

// One joint's true sensor. Copyable value type.
class TrueSensor {
 public:
  struct Params {
    SensorKind kind = SensorKind::kPotentiometer;
    // raw = c + A*tanh((deg - a0)/w) + b*(deg - a0); a potentiometer has A=0.
    double c = 2048;
    double a = 0;
    double a0_deg = 0;
    double w_deg = 1;
    double b = -31;
  };

  TrueSensor() = default;
  TrueSensor(std::string joint, JointInterval range, Params params, double noise_counts,
             double spike_probability, double spike_min_counts, double spike_max_counts);

  const std::string& joint() const { return joint_; }
  SensorKind kind() const { return params_.kind; }
  const JointInterval& range() const { return range_; }
  const Params& params() const { return params_; }
  double noise_counts() const { return noise_counts_; }

  // Noise-free, unquantised raw count at a true angle.
  double RawFromAngle(double angle_rad) const;
  // Inverse of RawFromAngle (see the file comment for its domain).
  double AngleFromRaw(double raw) const;
  // d raw / d angle, counts per degree (never 0 inside the inverse domain).
  double SlopeCountsPerDeg(double angle_rad) const;

  // One ADC reading at a true angle: noise, maybe a spike, rounded, clamped.
  // *spike (if non-null) says whether this reading is a spike.
  int Read(double angle_rad, std::mt19937_64& rng, bool* spike = nullptr) const;

  // The true curve sampled every step_deg over the joint range (both ends
  // included), as {raw (noise-free, unquantised), angle_deg} sorted by angle:
  // for the truth file.
  std::vector<CalibrationPoint> Table(double step_deg) const;

 private:
  double RawFromDeg(double deg) const;
  std::string joint_;
  JointInterval range_;
  Params params_;
  double noise_counts_ = 0;
  double spike_probability_ = 0;
  double spike_min_counts_ = 0;
  double spike_max_counts_ = 0;
};

// One sensor per spec.sensors entry (same order); ranges[i] is the range of
// spec.sensors[i].joint. InvalidArgument on bad options, a size mismatch or an
// empty/inverted range.
absl::StatusOr<std::vector<TrueSensor>> MakeTrueSensors(const RobotSpec& spec,
                                                        const std::vector<JointInterval>& ranges,
                                                        const TrueSensorOptions& options,
                                                        uint64_t seed);

// What SimulateSensorStream did that the output alone does not show.
struct SensorStreamTruth {
  // (sample, sensor) of every spike, in sample order.
  std::vector<std::pair<int, int>> spikes;
};

// The raw stream of all sensors: angles_rad is sensors x samples (column j is
// sample j, row i is sensors[i]); *raw gets the same shape. Sensor i draws from
// stream "sensor.noise/<joint>" of `seed`, so adding a sensor or changing one
// sensor's options leaves the others' noise unchanged.
absl::Status SimulateSensorStream(const std::vector<TrueSensor>& sensors,
                                  const Eigen::MatrixXd& angles_rad, uint64_t seed,
                                  Eigen::Matrix<uint16_t, Eigen::Dynamic, Eigen::Dynamic>* raw,
                                  SensorStreamTruth* truth = nullptr);

}  // namespace calib::sim

#endif  // CALIB_CALIB_SIM_SENSORS_H_
