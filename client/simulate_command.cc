// calibctl simulate: a robot's sessions with known ground truth, written as
// the documented CSV files (plus the robot config with its jig calibration
// and the truth record), and optionally uploaded to a calibd.
#include <google/protobuf/util/json_util.h>

#include <CLI/CLI.hpp>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "absl/time/clock.h"
#include "calib/compose.h"
#include "calib/model.h"
#include "calib/robot_spec_proto.h"
#include "calib/sim/simulator.h"
#include "client/cli_common.h"
#include "client/config_file.h"
#include "formats/csv.h"

#ifndef CALIB_DEFAULT_MODELS_DIR
#define CALIB_DEFAULT_MODELS_DIR "models"
#endif

namespace calib::calibctl {
namespace {

struct SimulateFlags {
  std::string out_dir;
  std::string builtin = "shadow_hand";
  std::string mjcf_path;
  std::string config_path;
  std::string models_dir;
  std::string loops = "th-ff,th-mf,th-rf,th-lf";
  std::string upload_robot;
  sim::SimulatorOptions options;
  double clock_offset_ms = 8;
  double site_error_mm = 2.5;
  // The true hand's model error (sim::ModelErrorOptions), in flag units.
  // --model-error sets the reference sizes for the knobs not given.
  bool model_error = false;
  double body_error_mm = 0;
  double axis_tilt_deg = 0;
  double joint_position_error_mm = 0;
  double fingertip_error_mm = 0;
};

// The file stem of a session's outputs: "<out>/<id>".
std::string Stem(const SimulateFlags& flags, const sim::SimulatedSession& session) {
  return (std::filesystem::path(flags.out_dir) / session.id).string();
}

absl::Status WriteSession(const SimulateFlags& flags, const sim::SimulatedSession& session) {
  formats::MocapTable mocap;
  mocap.marker_ids = session.marker_ids;
  mocap.timestamps_s = session.mocap_timestamps_s;
  mocap.visible = session.visible;
  mocap.positions_m.resize(session.positions_mm.size());
  for (size_t i = 0; i < session.positions_mm.size(); ++i) {
    mocap.positions_m[i] = session.visible[i / 3] ? session.positions_mm[i] / 1000.0f : 0.0f;
  }
  if (absl::Status s = formats::WriteMocapCsv(mocap, formats::LengthUnit::kMillimetre,
                                             Stem(flags, session) + ".mocap.csv");
      !s.ok()) {
    return s;
  }
  formats::SensorTable sensors;
  sensors.joints = session.joints;
  sensors.timestamps_s = session.sensor_timestamps_s;
  sensors.raw.assign(session.raw.begin(), session.raw.end());
  if (absl::Status s = formats::WriteSensorCsv(sensors, Stem(flags, session) + ".sensors.csv");
      !s.ok()) {
    return s;
  }
  return formats::WriteFileAtomically(Stem(flags, session) + ".true_angles.csv",
                                     sim::TrueAnglesCsv(session));
}

// Creates the robot and its sessions on the server, then uploads each one.
// With `json_out` (--json), prints nothing and leaves the robot's name and
// each upload's summary there.
absl::Status Upload(CommandContext& ctx, const SimulateFlags& flags,
                    const sim::Simulation& simulation, nlohmann::json* json_out) {
  absl::StatusOr<client::Connection*> connection = ctx.Connect();
  if (!connection.ok()) return connection.status();
  v1::CreateRobotRequest create_robot;
  create_robot.set_robot_id(flags.upload_robot);
  if (flags.mjcf_path.empty()) {
    create_robot.mutable_robot()->set_builtin_model(flags.builtin);
  } else {
    // The document with every file it refers to, as robot create sends it.
    if (absl::Status s = client::SetMjcfModel(flags.mjcf_path, create_robot.mutable_robot());
        !s.ok()) {
      return s;
    }
  }
  create_robot.mutable_robot()->set_display_name(
      absl::StrFormat("simulated (seed %d)", flags.options.seed));
  *create_robot.mutable_robot()->mutable_config() = RobotSpecToProto(simulation.robot);
  grpc::ClientContext robot_context;
  ctx.Prepare(&robot_context);
  v1::Robot robot;
  if (absl::Status s = client::ToAbslStatus(
          (*connection)->calib().CreateRobot(&robot_context, create_robot, &robot));
      !s.ok()) {
    return s;
  }
  if (json_out == nullptr) {
    std::cout << "created " << robot.name() << "\n";
  } else {
    (*json_out)["robot"] = robot.name();
  }

  for (const sim::SimulatedSession& session : simulation.sessions) {
    v1::CreateSessionRequest create_session;
    create_session.set_parent(robot.name());
    create_session.set_session_id(session.id);
    v1::Session* body = create_session.mutable_session();
    body->set_kind(session.loop_fingertips.empty() ? v1::Session::TRACKING
                                                   : v1::Session::LOOP_CLOSURE);
    for (const std::string& tip : session.loop_fingertips) body->add_loop_fingertips(tip);
    body->set_description(absl::StrFormat("simulated, seed %d", flags.options.seed));
    grpc::ClientContext session_context;
    ctx.Prepare(&session_context);
    v1::Session created;
    if (absl::Status s = client::ToAbslStatus(
            (*connection)->calib().CreateSession(&session_context, create_session, &created));
        !s.ok()) {
      return s;
    }
    UploadFlags upload;
    upload.session = created.name();
    upload.mocap_path = Stem(flags, session) + ".mocap.csv";
    upload.sensors_path = Stem(flags, session) + ".sensors.csv";
    upload.seal = true;
    nlohmann::json uploaded;
    if (absl::Status s = UploadFiles(ctx, upload, json_out ? &uploaded : nullptr); !s.ok()) {
      return s;
    }
    if (json_out != nullptr) (*json_out)["uploads"].push_back(std::move(uploaded));
  }
  return absl::OkStatus();
}

absl::Status RunSimulate(CommandContext& ctx, SimulateFlags flags) {
  // The loop pairs: "th-ff,th-mf" or "none".
  flags.options.loop_pairs.clear();
  if (flags.loops != "none" && !flags.loops.empty()) {
    for (absl::string_view pair : absl::StrSplit(flags.loops, ',')) {
      std::vector<std::string> tips = absl::StrSplit(pair, '-');
      if (tips.size() != 2) {
        return absl::InvalidArgumentError(
            absl::StrFormat("--loops: \"%s\" is not a pair like th-ff", std::string(pair)));
      }
      flags.options.loop_pairs.emplace_back(tips[0], tips[1]);
    }
  }
  flags.options.clocks.sensor_offset_s = flags.clock_offset_ms / 1000.0;
  flags.options.sites.hand_placed_sigma_m = flags.site_error_mm / 1000.0;
  sim::ModelErrorOptions& model_error = flags.options.model_error;
  model_error.body_position_sigma_m = flags.body_error_mm / 1000.0;
  model_error.axis_tilt_sigma_rad = flags.axis_tilt_deg * M_PI / 180.0;
  model_error.joint_position_sigma_m = flags.joint_position_error_mm / 1000.0;
  model_error.fingertip_position_sigma_m = flags.fingertip_error_mm / 1000.0;

  // The robot as a user brings it: an MJCF and its measured config.
  std::string mjcf_path = flags.mjcf_path;
  std::string config_path = flags.config_path;
  if (mjcf_path.empty()) {
    absl::StatusOr<BuiltinModelPaths> builtin = FindBuiltinModel(flags.models_dir, flags.builtin);
    if (!builtin.ok()) return builtin.status();
    mjcf_path = builtin->mjcf_path;
    if (config_path.empty()) config_path = builtin->config_path;
  } else if (config_path.empty()) {
    return absl::InvalidArgumentError("--mjcf needs --config (the robot config file)");
  }
  absl::StatusOr<v1::RobotConfig> config = client::LoadRobotConfig(config_path);
  if (!config.ok()) return config.status();
  absl::StatusOr<RobotSpec> spec = RobotSpecFromProto(*config);
  if (!spec.ok()) return spec.status();
  absl::StatusOr<ComposedModel> composed = ComposeModelFromFile(mjcf_path, *spec, {});
  if (!composed.ok()) return composed.status();
  for (const std::string& dropped : composed->dropped) {
    std::cerr << "calibctl: note: dropped " << dropped << "\n";
  }

  // The simulator reports no progress; say what it is doing, since a
  // 10-minute session takes a while.
  if (!ctx.flags.json) {
    std::cerr << absl::StrFormat(
        "simulating %g s of tracking%s (seed %d%s)...\n", flags.options.motion.duration_s,
        flags.options.loop_pairs.empty()
            ? ""
            : absl::StrFormat(" and %d loop-closure sessions of %g s",
                              flags.options.loop_pairs.size(), flags.options.loop.duration_s),
        flags.options.seed,
        model_error.any()
            ? absl::StrFormat("; model error: bodies %g mm, axes %g deg, joints %g mm, "
                              "fingertips %g mm",
                              flags.body_error_mm, flags.axis_tilt_deg,
                              flags.joint_position_error_mm, flags.fingertip_error_mm)
            : "");
  }
  const absl::Time start = absl::Now();
  absl::StatusOr<sim::Simulation> simulation = sim::Simulate(*composed, flags.options);
  if (!simulation.ok()) return simulation.status();
  const double simulate_s = absl::ToDoubleSeconds(absl::Now() - start);

  // Files: robot.json, truth.json, and per session mocap/sensors/true angles.
  std::filesystem::create_directories(flags.out_dir);
  std::string robot_json;
  google::protobuf::util::JsonPrintOptions print;
  print.add_whitespace = true;
  print.preserve_proto_field_names = true;
  (void)google::protobuf::util::MessageToJsonString(RobotSpecToProto(simulation->robot),
                                                    &robot_json, print);
  const std::filesystem::path out(flags.out_dir);
  if (absl::Status s = formats::WriteFileAtomically((out / "robot.json").string(), robot_json);
      !s.ok()) {
    return s;
  }
  if (absl::Status s =
          formats::WriteFileAtomically((out / "truth.json").string(), sim::TruthToJson(*simulation));
      !s.ok()) {
    return s;
  }
  int64_t bytes = 0;
  nlohmann::json json = {{"out_dir", flags.out_dir}, {"seed", flags.options.seed}};
  for (const sim::SimulatedSession& session : simulation->sessions) {
    if (absl::Status s = WriteSession(flags, session); !s.ok()) return s;
    for (const char* suffix : {".mocap.csv", ".sensors.csv", ".true_angles.csv"}) {
      bytes += static_cast<int64_t>(std::filesystem::file_size(Stem(flags, session) + suffix));
    }
    const double occluded_fraction =
        static_cast<double>(session.occluded_samples) / std::max<double>(1, session.visible.size());
    if (ctx.flags.json) {
      nlohmann::json entry = {
          {"id", session.id},
          {"kind", session.loop_fingertips.empty() ? "tracking" : "loop_closure"},
          {"mocap_frames", session.mocap_timestamps_s.size()},
          {"sensor_samples", session.sensor_timestamps_s.size()},
          {"occluded_fraction", occluded_fraction},
          {"ghost_samples", session.ghost_samples},
          {"sensor_spikes", session.sensor_spikes},
          {"files_stem", Stem(flags, session)}};
      if (!session.loop_fingertips.empty()) {
        entry["loop_fingertips"] = session.loop_fingertips;
        entry["max_contact_error_m"] = session.max_contact_error_m;
      }
      json["sessions"].push_back(std::move(entry));
      continue;
    }
    std::cout << absl::StrFormat(
        "%-12s %7d mocap frames, %7d sensor samples, %.2f%% occluded, %d ghosts, %d spikes%s\n",
        session.id, session.mocap_timestamps_s.size(), session.sensor_timestamps_s.size(),
        100.0 * occluded_fraction, session.ghost_samples, session.sensor_spikes,
        session.loop_fingertips.empty()
            ? ""
            : absl::StrFormat(", max contact error %.3f mm", 1e3 * session.max_contact_error_m));
  }
  if (ctx.flags.json) {
    json["simulate_s"] = simulate_s;
    json["bytes_written"] = bytes;
    if (!flags.upload_robot.empty()) {
      if (absl::Status s = Upload(ctx, flags, *simulation, &json); !s.ok()) return s;
    }
    std::cout << json.dump(2) << "\n";
    return absl::OkStatus();
  }
  std::cout << absl::StrFormat(
      "simulated in %.1f s; wrote %s to %s (robot.json, truth.json, "
      "<session>.mocap.csv|.sensors.csv|.true_angles.csv)\n",
      simulate_s, FormatBytes(bytes), flags.out_dir);
  if (!flags.upload_robot.empty()) return Upload(ctx, flags, *simulation, nullptr);
  return absl::OkStatus();
}

}  // namespace

void AddSimulateCommand(CLI::App& app, CommandContext& ctx) {
  auto flags = std::make_shared<SimulateFlags>();
  flags->models_dir = CALIB_DEFAULT_MODELS_DIR;
  if (const char* env = std::getenv("CALIB_MODELS_DIR")) flags->models_dir = env;
  sim::SimulatorOptions& o = flags->options;
  CLI::App* cmd = app.add_subcommand(
      "simulate", "Simulate a robot's tracking and loop-closure sessions with known ground truth.");
  cmd->add_option("--out", flags->out_dir, "output directory")->required();
  cmd->add_option("--builtin", flags->builtin, "built-in model")->capture_default_str();
  cmd->add_option("--mjcf", flags->mjcf_path, "your robot's MJCF instead of a built-in one");
  cmd->add_option("--config", flags->config_path, "robot config (JSON/YAML) with the markers");
  cmd->add_option("--models-dir", flags->models_dir, "built-in models")->capture_default_str();
  cmd->add_option("--seed", o.seed, "seed: same seed, byte-identical output")
      ->capture_default_str();
  cmd->add_option("--duration-s", o.motion.duration_s, "tracking session length")
      ->capture_default_str();
  cmd->add_option("--loop-duration-s", o.loop.duration_s, "each loop-closure session's length")
      ->capture_default_str();
  cmd->add_option("--loops", flags->loops, "loop-closure pairs, or none")->capture_default_str();
  cmd->add_option("--noise-mm", o.mocap.noise_mm, "marker noise sigma per axis")
      ->capture_default_str();
  cmd->add_option("--occlusion", o.mocap.occlusion_fraction, "occluded fraction of samples")
      ->capture_default_str();
  cmd->add_option("--thumb-occlusion", o.mocap.thumb_occlusion_fraction,
                  "occluded fraction for thumb markers")
      ->capture_default_str();
  cmd->add_option("--ghosts", o.mocap.ghost_fraction, "ghost-marker fraction of samples")
      ->capture_default_str();
  cmd->add_option("--clock-offset-ms", flags->clock_offset_ms, "sensor clock - mocap clock")
      ->capture_default_str();
  cmd->add_option("--site-error-mm", flags->site_error_mm,
                  "hand-placed markers' true offset from the measured position (sigma)")
      ->capture_default_str();
  cmd->add_option("--jig-error-deg", o.jig.finger_placement_sigma_deg, "finger jig error sigma")
      ->capture_default_str();
  cmd->add_option("--thumb-jig-error-deg", o.jig.thumb_placement_sigma_deg, "thumb jig error sigma")
      ->capture_default_str();
  cmd->add_option("--sensor-noise-counts", o.sensors.noise_counts, "sensor noise sigma")
      ->capture_default_str();
  cmd->add_option("--spike-probability", o.sensors.spike_probability,
                  "chance of a sensor spike per sample")
      ->capture_default_str();
  cmd->add_option("--ghost-run-frames", o.mocap.ghost_run_max_frames,
                  "longest run of frames one ghost persists")
      ->capture_default_str();
  cmd->add_option("--occlusion-run-frames", o.mocap.occlusion_run_max_frames,
                  "longest occlusion run, frames")
      ->capture_default_str();
  cmd->add_option("--clock-jitter-s", o.clocks.sensor_jitter_s, "sensor clock jitter sigma")
      ->capture_default_str();
  cmd->add_option("--dwell-fraction", o.motion.dwell_fraction,
                  "share of the tracking session spent resting at joint limits")
      ->capture_default_str();
  cmd->add_option("--fast-fraction", o.motion.fast_segment_fraction,
                  "share of the tracking session in fast segments")
      ->capture_default_str();
  // Model error: the true hand differs from the MJCF (calib/sim/model_error.h).
  CLI::Option* body_error =
      cmd->add_option("--body-error-mm", flags->body_error_mm,
                      "true hand: each moving body's origin off the MJCF's (sigma per axis)");
  CLI::Option* axis_tilt = cmd->add_option(
      "--axis-tilt-deg", flags->axis_tilt_deg,
      "true hand: each hinge axis tilted off the MJCF's (sigma per perpendicular component)");
  CLI::Option* joint_position = cmd->add_option(
      "--joint-position-error-mm", flags->joint_position_error_mm,
      "true hand: each hinge anchor off the MJCF's, across the axis (sigma per component)");
  CLI::Option* fingertip_error =
      cmd->add_option("--fingertip-error-mm", flags->fingertip_error_mm,
                      "true hand: each fingertip centre off the config's (sigma per axis)");
  for (CLI::Option* knob : {body_error, axis_tilt, joint_position, fingertip_error}) {
    knob->capture_default_str();
  }
  cmd->add_flag("--model-error", flags->model_error,
                "the reference model error: 0.3 mm bodies and fingertips, 0.5 deg axis tilt "
                "(0.71 deg rms), 0 mm anchors; a knob flag given too overrides its size");
  cmd->add_option("--upload", flags->upload_robot,
                  "also create this robot on the server and upload every session (sealed)");
  SetExample(cmd,
             "  calibctl simulate --out sim --seed 7\n"
             "  calibctl simulate --out sim --seed 7 --model-error\n"
             "  calibctl simulate --out sim --duration-s 60 --upload sim-hand-7");
  cmd->callback([&ctx, flags, body_error, axis_tilt, joint_position, fingertip_error] {
    if (flags->model_error) {
      const sim::ModelErrorOptions reference = sim::ModelErrorOptions::Reference();
      if (body_error->count() == 0) flags->body_error_mm = 1e3 * reference.body_position_sigma_m;
      if (axis_tilt->count() == 0)
        flags->axis_tilt_deg = reference.axis_tilt_sigma_rad * 180 / M_PI;
      if (joint_position->count() == 0)
        flags->joint_position_error_mm = 1e3 * reference.joint_position_sigma_m;
      if (fingertip_error->count() == 0)
        flags->fingertip_error_mm = 1e3 * reference.fingertip_position_sigma_m;
    }
    ctx.action = [&ctx, flags] { return RunSimulate(ctx, *flags); };
  });
}

}  // namespace calib::calibctl
