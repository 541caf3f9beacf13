#include "calib/sim/simulator.h"

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <tuple>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "calib/sim/rng.h"

namespace calib::sim {
namespace {

constexpr double kRadToDeg = 180.0 / M_PI;

// Each session draws its streams from its own seed, so adding a loop pair or
// lengthening one session leaves the others unchanged.
uint64_t SessionSeed(uint64_t seed, const std::string& session_id) {
  return DeriveSeed(seed, absl::StrCat("session/", session_id));
}

// Samples the trajectory at the clock's true times: sensors x samples.
Eigen::MatrixXd AnglesAtTimes(const JointTrajectory& trajectory, const std::vector<double>& t_s) {
  Eigen::MatrixXd angles(trajectory.num_joints(), static_cast<Eigen::Index>(t_s.size()));
  Eigen::VectorXd column(trajectory.num_joints());
  for (size_t i = 0; i < t_s.size(); ++i) {
    trajectory.AnglesAt(t_s[i], &column);
    angles.col(static_cast<Eigen::Index>(i)) = column;
  }
  return angles;
}

// Runs one session through clocks, sensors and the mocap observation model;
// the markers are placed by the true hand's kinematics.
absl::StatusOr<SimulatedSession> SimulateSession(const ComposedModel& true_hand,
                                                 const SimulatorOptions& options,
                                                 const SimulationTruth& truth,
                                                 const JointTrajectory& trajectory,
                                                 SimulatedSession session) {
  const uint64_t seed = SessionSeed(options.seed, session.id);
  absl::StatusOr<SessionClocks> clocks =
      MakeSessionClocks(trajectory.duration_s(), options.clocks, seed);
  if (!clocks.ok()) return clocks.status();

  // Sensors: the true curves read at the sensor stream's true times.
  const RobotSpec& spec = true_hand.spec;
  for (const SensorSpec& s : spec.sensors) session.joints.push_back(s.joint);
  session.sensor_timestamps_s = clocks->sensor.stamp_s;
  const Eigen::MatrixXd sensor_angles = AnglesAtTimes(trajectory, clocks->sensor.true_time_s);
  Eigen::Matrix<uint16_t, Eigen::Dynamic, Eigen::Dynamic> raw;
  SensorStreamTruth sensor_truth;
  if (absl::Status s =
          SimulateSensorStream(truth.sensors, sensor_angles, seed, &raw, &sensor_truth);
      !s.ok()) {
    return s;
  }
  session.sensor_spikes = static_cast<int64_t>(sensor_truth.spikes.size());
  session.raw.resize(static_cast<size_t>(raw.size()));
  // raw is sensors x samples (column-major), i.e. already [sample][joint].
  std::copy(raw.data(), raw.data() + raw.size(), session.raw.begin());

  // Mocap: true sites on the true pose, seen through the transform.
  session.true_angles_rad = AnglesAtTimes(trajectory, clocks->mocap.true_time_s);
  absl::StatusOr<MjDataPtr> data = true_hand.model.MakeData();
  if (!data.ok()) return data.status();
  const Eigen::Index frames = session.true_angles_rad.cols();
  std::vector<Eigen::Matrix3Xd> model_positions(static_cast<size_t>(frames));
  for (Eigen::Index f = 0; f < frames; ++f) {
    true_hand.MarkerPositions(session.true_angles_rad.col(f), truth.true_sites_in_body, data->get(),
                              &model_positions[f]);
  }
  absl::StatusOr<MocapObservations> seen =
      ObserveMarkers(spec, model_positions, truth.mocap_to_model, options.mocap, seed);
  if (!seen.ok()) return seen.status();
  model_positions.clear();

  const size_t markers = spec.markers.size();
  for (const MarkerSpec& m : spec.markers) session.marker_ids.push_back(m.id);
  session.mocap_timestamps_s = clocks->mocap.stamp_s;
  session.positions_mm.reserve(static_cast<size_t>(frames) * markers * 3);
  session.visible.reserve(static_cast<size_t>(frames) * markers);
  for (Eigen::Index f = 0; f < frames; ++f) {
    for (size_t m = 0; m < markers; ++m) {
      const MarkerState state = seen->state[f][m];
      session.occluded_samples += state == MarkerState::kOccluded;
      session.ghost_samples += state == MarkerState::kGhost;
      session.visible.push_back(state != MarkerState::kOccluded);
      for (int a = 0; a < 3; ++a) {
        session.positions_mm.push_back(static_cast<float>(seen->position_mm[f](a, m)));
      }
    }
  }
  return session;
}

nlohmann::ordered_json Vector(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

// "model_error": the options (sigmas; the tilt in degrees per component),
// then per sensor joint its nominal and true axis line (body frame) and the
// tilt between the axes, per moving body its body_pos offset, per fingertip
// its site offset; all in metres, in spec order.
nlohmann::ordered_json ModelErrorJson(const SimulationTruth& truth) {
  const ModelErrorOptions& o = truth.model_error_options;
  nlohmann::ordered_json out;
  out["options"] = {{"body_position_sigma_m", o.body_position_sigma_m},
                    {"axis_tilt_sigma_deg", o.axis_tilt_sigma_rad * kRadToDeg},
                    {"joint_position_sigma_m", o.joint_position_sigma_m},
                    {"fingertip_position_sigma_m", o.fingertip_position_sigma_m}};
  nlohmann::ordered_json joints = nlohmann::ordered_json::array();
  for (const JointAxisTruth& j : truth.model_error.joints) {
    const double cos_tilt = std::clamp(j.nominal_axis.dot(j.true_axis), -1.0, 1.0);
    joints.push_back({{"joint", j.joint},
                      {"nominal_axis", Vector(j.nominal_axis)},
                      {"true_axis", Vector(j.true_axis)},
                      {"tilt_deg", std::acos(cos_tilt) * kRadToDeg},
                      {"nominal_position_m", Vector(j.nominal_position_m)},
                      {"true_position_m", Vector(j.true_position_m)}});
  }
  out["joints"] = joints;
  for (const auto& [key, name_key, offsets] :
       {std::tuple("bodies", "body", &truth.model_error.bodies),
        std::tuple("fingertips", "fingertip", &truth.model_error.fingertips)}) {
    nlohmann::ordered_json list = nlohmann::ordered_json::array();
    for (const PositionOffset& p : *offsets)
      list.push_back({{name_key, p.name}, {"offset_m", Vector(p.offset_m)}});
    out[key] = list;
  }
  return out;
}

}  // namespace

std::vector<JointInterval> SensorJointRanges(const ComposedModel& composed) {
  std::vector<JointInterval> ranges;
  for (int joint_id : composed.sensor_joint_ids) {
    const JointRange range = composed.model.GetJointRange(joint_id);
    ranges.push_back({range.lower, range.upper});
  }
  return ranges;
}

absl::Status SimulatorOptions::Validate() const {
  for (const absl::Status& s :
       {motion.Validate(), loop.Validate(), sensors.Validate(), jig.Validate(), sites.Validate(),
        transform.Validate(), mocap.Validate(), clocks.Validate(), model_error.Validate()}) {
    if (!s.ok()) return s;
  }
  for (size_t i = 0; i < loop_pairs.size(); ++i) {
    if (loop_pairs[i].first.empty() || loop_pairs[i].first == loop_pairs[i].second) {
      return absl::InvalidArgumentError(
          absl::StrFormat("loop_pairs[%d] is (\"%s\", \"%s\"); must name two different fingertips",
                          i, loop_pairs[i].first, loop_pairs[i].second));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<Simulation> Simulate(const ComposedModel& nominal, const SimulatorOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  const RobotSpec& spec = nominal.spec;
  for (const auto& [thumb, finger] : options.loop_pairs) {
    for (const std::string& tip : {thumb, finger}) {
      if (spec.FingertipIndex(tip) < 0) {
        return absl::InvalidArgumentError(
            absl::StrFormat("loop_pairs: \"%s\" is not a fingertip of the robot", tip));
      }
    }
  }

  // The hand's hidden truth: its kinematics, sensor curves, jig tables,
  // sites, transform. Everything below computes kinematics on the true hand;
  // with the knobs off it is a bit-for-bit copy of the nominal one.
  Simulation sim;
  sim.truth.seed = options.seed;
  sim.truth.model_error_options = options.model_error;
  absl::StatusOr<ComposedModel> made =
      TrueHand(nominal, options.model_error, options.seed, &sim.truth.model_error);
  if (!made.ok()) return made.status();
  const ComposedModel& true_hand = *made;
  absl::StatusOr<std::vector<TrueSensor>> sensors =
      MakeTrueSensors(spec, SensorJointRanges(true_hand), options.sensors, options.seed);
  if (!sensors.ok()) return sensors.status();
  sim.truth.sensors = std::move(*sensors);
  absl::StatusOr<std::vector<JigCalibration>> jig =
      SimulateJigCalibration(sim.truth.sensors, options.jig, options.seed);
  if (!jig.ok()) return jig.status();
  sim.truth.jig = std::move(*jig);
  sim.robot = spec;  // the nominal config: what a user brings
  if (absl::Status s = ApplyJigCalibration(sim.truth.jig, &sim.robot); !s.ok()) return s;
  absl::StatusOr<std::vector<Eigen::Vector3d>> sites =
      PerturbSites(spec, options.sites, options.seed);
  if (!sites.ok()) return sites.status();
  sim.truth.true_sites_in_body = std::move(*sites);
  sim.truth.mocap_to_model = RandomMocapToModel(options.transform, options.seed);
  sim.truth.sensor_clock_offset_s = options.clocks.sensor_offset_s;

  // The tracking session, then one loop-closure session per pair.
  absl::StatusOr<JointTrajectory> tracking =
      GenerateTrackingMotion(true_hand, options.motion, SessionSeed(options.seed, "tracking"));
  if (!tracking.ok()) return tracking.status();
  SimulatedSession tracking_session;
  tracking_session.id = "tracking";
  absl::StatusOr<SimulatedSession> session =
      SimulateSession(true_hand, options, sim.truth, *tracking, std::move(tracking_session));
  if (!session.ok()) return session.status();
  sim.sessions.push_back(std::move(*session));

  for (const auto& [thumb, finger] : options.loop_pairs) {
    const std::string id = absl::StrCat("loop-", thumb, "-", finger);
    absl::StatusOr<LoopClosureMotion> loop = GenerateLoopClosureMotion(
        true_hand, thumb, finger, options.loop, SessionSeed(options.seed, id));
    if (!loop.ok()) return loop.status();
    SimulatedSession loop_session;
    loop_session.id = id;
    loop_session.loop_fingertips = {thumb, finger};
    loop_session.max_contact_error_m = loop->max_contact_error_m;
    session =
        SimulateSession(true_hand, options, sim.truth, loop->trajectory, std::move(loop_session));
    if (!session.ok()) return session.status();
    sim.sessions.push_back(std::move(*session));
  }
  return sim;
}

std::string TruthToJson(const Simulation& sim) {
  // Schema "calib.sim.truth/1": everything needed to score a calibration.
  nlohmann::ordered_json truth;
  truth["schema"] = "calib.sim.truth/1";
  truth["seed"] = sim.truth.seed;
  const RigidTransform& t = sim.truth.mocap_to_model;
  nlohmann::ordered_json rotation = nlohmann::ordered_json::array();
  for (int r = 0; r < 3; ++r)
    rotation.push_back({t.rotation(r, 0), t.rotation(r, 1), t.rotation(r, 2)});
  truth["mocap_to_model"] = {{"rotation", rotation}, {"translation_m", Vector(t.translation_m)}};
  truth["sensor_clock_offset_s"] = sim.truth.sensor_clock_offset_s;

  nlohmann::ordered_json sites = nlohmann::ordered_json::array();
  for (size_t i = 0; i < sim.robot.markers.size(); ++i) {
    const MarkerSpec& m = sim.robot.markers[i];
    sites.push_back({{"marker_id", m.id},
                     {"body", m.body},
                     {"measured_m", Vector(m.position_m)},
                     {"true_m", Vector(sim.truth.true_sites_in_body[i])}});
  }
  truth["sites"] = sites;
  if (sim.truth.model_error_options.any()) truth["model_error"] = ModelErrorJson(sim.truth);

  // True curves as dense tables (raw, angle_deg), beside the jig's errors.
  nlohmann::ordered_json sensors = nlohmann::ordered_json::array();
  for (size_t i = 0; i < sim.truth.sensors.size(); ++i) {
    const TrueSensor& s = sim.truth.sensors[i];
    nlohmann::ordered_json curve = nlohmann::ordered_json::array();
    for (const CalibrationPoint& p : s.Table(/*step_deg=*/0.5))
      curve.push_back({p.raw, p.angle_deg});
    nlohmann::ordered_json jig = nlohmann::ordered_json::array();
    const JigCalibration& j = sim.truth.jig[i];
    for (size_t k = 0; k < j.table.size(); ++k) {
      jig.push_back({{"raw", j.table[k].raw},
                     {"nominal_deg", j.table[k].angle_deg},
                     {"true_deg", j.true_angle_deg[k]},
                     {"error_deg", j.error_deg[k]}});
    }
    sensors.push_back(
        {{"joint", s.joint()},
         {"kind", s.kind() == SensorKind::kHall ? "HALL" : "POTENTIOMETER"},
         {"range_deg", {s.range().lower_rad * kRadToDeg, s.range().upper_rad * kRadToDeg}},
         {"noise_counts", s.noise_counts()},
         {"true_curve_raw_deg", curve},
         {"jig", jig}});
  }
  truth["sensors"] = sensors;

  nlohmann::ordered_json sessions = nlohmann::ordered_json::array();
  for (const SimulatedSession& s : sim.sessions) {
    nlohmann::ordered_json entry = {{"id", s.id},
                                    {"mocap_frames", s.mocap_timestamps_s.size()},
                                    {"sensor_samples", s.sensor_timestamps_s.size()},
                                    {"occluded_samples", s.occluded_samples},
                                    {"ghost_samples", s.ghost_samples},
                                    {"sensor_spikes", s.sensor_spikes},
                                    {"true_angles_file", s.id + ".true_angles.csv"}};
    if (!s.loop_fingertips.empty()) {
      entry["loop_fingertips"] = s.loop_fingertips;
      entry["max_contact_error_m"] = s.max_contact_error_m;
    }
    sessions.push_back(entry);
  }
  truth["sessions"] = sessions;
  return truth.dump(2) + "\n";
}

std::string TrueAnglesCsv(const SimulatedSession& session) {
  std::string out = "timestamp_s";
  for (const std::string& joint : session.joints) absl::StrAppend(&out, ",", joint);
  out += "\n";
  for (Eigen::Index f = 0; f < session.true_angles_rad.cols(); ++f) {
    absl::StrAppendFormat(&out, "%.6f", session.mocap_timestamps_s[f]);
    for (Eigen::Index j = 0; j < session.true_angles_rad.rows(); ++j) {
      absl::StrAppendFormat(&out, ",%.5f", session.true_angles_rad(j, f) * kRadToDeg);
    }
    out += "\n";
  }
  return out;
}

}  // namespace calib::sim
