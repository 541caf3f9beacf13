// The session simulator: a robot's tracking session and its loop-closure
// sessions, generated from a composed model whose true calibration is known.
//
// There is no hand on these machines, so every accuracy claim calib makes is
// measured against this simulator. It chains the pieces in calib/sim/:
//   motion (motion.h, loop_closure.h) -> true joint angles over time;
//   clocks (mocap.h)                  -> mocap and sensor stamps on their own clocks;
//   true sensors (sensors.h)          -> raw counts (noise, 12-bit, spikes);
//   jig (jig.h)                       -> the manual calibration a jig would give;
//   true sites + transform (mocap.h)  -> what the mocap system reports, in mm;
//   model error (model_error.h)       -> the true hand all kinematics run on
//                                        (markers, extension tips, loop contacts),
//                                        while the returned robot config and the
//                                        model the caller passed stay nominal.
// Everything is deterministic for SimulatorOptions::seed: the same options
// give byte-identical output.
//
// Example:
//   absl::StatusOr<ComposedModel> hand = ComposeModelFromFile(mjcf, measured_spec, {});
//   absl::StatusOr<Simulation> sim = Simulate(*hand, SimulatorOptions{.seed = 7});
//   for (const SimulatedSession& s : sim->sessions) Write(s);
//   std::string truth = TruthToJson(*sim);
#ifndef CALIB_CALIB_SIM_SIMULATOR_H_
#define CALIB_CALIB_SIM_SIMULATOR_H_

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "calib/compose.h"
#include "calib/robot_spec.h"
#include "calib/sim/jig.h"
#include "calib/sim/loop_closure.h"
#include "calib/sim/mocap.h"
#include "calib/sim/model_error.h"
#include "calib/sim/motion.h"
#include "calib/sim/sensors.h"

namespace calib::sim {

struct SimulatorOptions {
  // Seeds every random stream (each component derives its own from it).
  uint64_t seed = 1;
  // The tracking session; 600 s is the "10-minute reference session".
  MotionOptions motion;
  // One loop-closure session per pair (thumb fingertip, finger fingertip).
  std::vector<std::pair<std::string, std::string>> loop_pairs = {
      {"th", "ff"}, {"th", "mf"}, {"th", "rf"}, {"th", "lf"}};
  LoopClosureOptions loop;
  TrueSensorOptions sensors;
  JigOptions jig;
  SiteOptions sites;
  TransformOptions transform;
  MocapOptions mocap;
  ClockOptions clocks;
  // The true hand's deviation from the nominal MJCF; off by default.
  ModelErrorOptions model_error;

  // OK, or INVALID_ARGUMENT naming the field, its value and the rule.
  absl::Status Validate() const;
};

// One simulated session in the upload's column layout.
struct SimulatedSession {
  std::string id;                            // "tracking", "loop-th-ff", ...
  std::vector<std::string> loop_fingertips;  // empty for tracking
  // Mocap stream, mocap clock. positions_mm is [frame][marker][xyz] in
  // millimetres (like the real system); visible is [frame][marker] (ghosts
  // are reported visible, at a wrong position).
  std::vector<std::string> marker_ids;
  std::vector<double> mocap_timestamps_s;
  std::vector<float> positions_mm;
  std::vector<uint8_t> visible;
  // Sensor stream, sensor clock: raw counts [sample][joint].
  std::vector<std::string> joints;
  std::vector<double> sensor_timestamps_s;
  std::vector<uint16_t> raw;
  // Truth: the joint angles (joints x mocap frames, radians) at each mocap
  // frame's true time, and what the observation model did.
  Eigen::MatrixXd true_angles_rad;
  int64_t occluded_samples = 0;
  int64_t ghost_samples = 0;
  int64_t sensor_spikes = 0;
  double max_contact_error_m = 0;  // loop-closure sessions
};

struct SimulationTruth {
  uint64_t seed = 0;
  RigidTransform mocap_to_model;
  double sensor_clock_offset_s = 0;                 // sensor clock - mocap clock
  std::vector<Eigen::Vector3d> true_sites_in_body;  // spec.markers order
  std::vector<TrueSensor> sensors;                  // spec.sensors order
  std::vector<JigCalibration> jig;                  // spec.sensors order
  // The true hand (TrueHand with SimulatorOptions::model_error and the
  // seed): its options, and what it changed (zeros when off).
  ModelErrorOptions model_error_options;
  ModelErrorTruth model_error;
};

struct Simulation {
  // The robot config a user would bring: the measured marker positions and
  // the jig's manual calibration tables.
  RobotSpec robot;
  std::vector<SimulatedSession> sessions;  // tracking first, then loops
  SimulationTruth truth;
};

// The range of each sensor joint (spec.sensors order), from the model.
std::vector<JointInterval> SensorJointRanges(const ComposedModel& composed);

// Simulates the robot whose nominal model is `nominal` (the user's MJCF and
// config, composed); the sessions come from its true hand (model_error.h).
// INVALID_ARGUMENT for bad options or a loop pair naming an unknown
// fingertip; the motion generators' errors otherwise.
absl::StatusOr<Simulation> Simulate(const ComposedModel& nominal, const SimulatorOptions& options);

// The truth record as JSON (documented in the body; stable key order, fixed
// number formatting, so equal simulations give equal text). Per-frame angles
// are not in it: see TrueAnglesCsv. The "model_error" object is written only
// when a model-error knob is on, so files made with the knobs off are the
// same bytes as before the knobs existed.
std::string TruthToJson(const Simulation& simulation);

// A session's true joint angles, one row per mocap frame:
// "timestamp_s,<joint>,..." in degrees, with the mocap clock's timestamps.
std::string TrueAnglesCsv(const SimulatedSession& session);

}  // namespace calib::sim

#endif  // CALIB_CALIB_SIM_SIMULATOR_H_
