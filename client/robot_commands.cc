// calibctl robot create|list|show|delete.

#include <google/protobuf/util/json_util.h>

#include <CLI/CLI.hpp>
#include <cstdlib>
#include <iostream>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>

#include "absl/algorithm/container.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/strip.h"
#include "calib/model.h"
#include "client/cli_common.h"
#include "client/config_file.h"
#include "formats/csv.h"
#include "formats/shadow_calibration.h"

#ifndef CALIB_DEFAULT_MODELS_DIR
#define CALIB_DEFAULT_MODELS_DIR "models"
#endif

namespace calib::calibctl {
namespace {

struct CreateFlags {
  std::string robot_id;
  std::string builtin;
  std::string mjcf_path;
  std::string config_path;
  std::string display_name;
  std::string request_id;
  // --manual-calibration: Shadow's calibration.yaml, merged into the config.
  std::string manual_calibration_path;
  formats::ShadowImportOptions import;
  std::string models_dir;
};

std::string Join3(const google::protobuf::RepeatedField<double>& values) {
  return absl::StrCat("[", absl::StrJoin(values, ", "), "]");
}

void PrintRobot(const calib::v1::Robot& robot) {
  std::cout << robot.name();
  if (!robot.display_name().empty()) std::cout << "  (" << robot.display_name() << ")";
  std::cout << "\n";
  std::cout << "  model:      "
            << (robot.has_builtin_model()
                    ? absl::StrCat("built-in ", robot.builtin_model())
                    : absl::StrCat("MJCF document, ", FormatBytes(robot.mjcf().size())))
            << "\n";
  if (robot.has_model_snapshot()) {
    const calib::v1::ModelSnapshot& snapshot = robot.model_snapshot();
    std::cout << "  snapshot:   sha256 " << snapshot.sha256() << " (" << snapshot.files_size()
              << (snapshot.files_size() == 1 ? " file, " : " files, ")
              << FormatBytes(snapshot.total_bytes()) << ")\n";
    for (const calib::v1::ModelSnapshotFile& file : snapshot.files()) {
      std::cout << "    " << file.name() << "  " << FormatBytes(file.size_bytes()) << "\n";
    }
  } else {
    std::cout << "  snapshot:   none (created before model snapshots: compiles "
              << (robot.has_builtin_model() ? "the built-in model as calibd's models/ holds it"
                                            : "its MJCF document")
              << ")\n";
  }
  std::cout << "  created:    " << FormatTime(robot.create_time()) << "\n";
  std::cout << "  active:     "
            << (robot.active_calibration().empty()
                    ? std::string("none (the manual tables; calibctl calibration activate)")
                    : absl::StrCat(robot.active_calibration(), " since ",
                                   FormatTime(robot.active_since())))
            << "\n";
  const calib::v1::ModelSummary& summary = robot.model_summary();
  std::cout << "  compiled:   " << summary.joints() << " joints, " << summary.bodies()
            << " bodies, " << summary.sites() << " sites\n";

  const calib::v1::RobotConfig& config = robot.config();
  std::cout << "\nsensors (" << config.sensors_size() << "):\n";
  Table sensors({"  JOINT", "KIND", "CALIBRATION POINTS"});
  for (const calib::v1::JointSensor& sensor : config.sensors()) {
    sensors.AddRow({"  " + sensor.joint(), calib::v1::SensorKind_Name(sensor.kind()),
                    absl::StrCat(sensor.manual_calibration_size())});
  }
  if (config.sensors_size() > 0) sensors.Print(std::cout);

  std::cout << "\nmarkers (" << config.markers_size() << "):\n";
  Table markers({"  ID", "ON", "POSITION (m)", "SIGMA (m)"});
  for (const calib::v1::Marker& marker : config.markers()) {
    const bool on_extension = !marker.extension().empty();
    markers.AddRow({"  " + marker.id(),
                    on_extension ? "extension " + marker.extension() : marker.body(),
                    on_extension ? "tip" : Join3(marker.position_m()),
                    on_extension ? "-" : absl::StrCat(marker.position_sigma_m())});
  }
  if (config.markers_size() > 0) markers.Print(std::cout);

  if (config.extensions_size() > 0) {
    std::cout << "\nextensions (" << config.extensions_size() << "):\n";
    Table extensions({"  NAME", "BODY", "BASE (m)", "TIP (m)", "TIP SIGMA (m)"});
    for (const calib::v1::Extension& extension : config.extensions()) {
      extensions.AddRow({"  " + extension.name(), extension.body(), Join3(extension.base_m()),
                         Join3(extension.tip_m()), absl::StrCat(extension.tip_sigma_m())});
    }
    extensions.Print(std::cout);
  }
  if (config.fingertips_size() > 0) {
    std::cout << "\nfingertips (" << config.fingertips_size() << "):\n";
    Table fingertips({"  NAME", "BODY", "POSITION (m)", "RADIUS (m)"});
    for (const calib::v1::Fingertip& tip : config.fingertips()) {
      fingertips.AddRow(
          {"  " + tip.name(), tip.body(), Join3(tip.position_m()), absl::StrCat(tip.radius_m())});
    }
    fingertips.Print(std::cout);
  }
}

// The config the manual tables merge into: --config, else (--builtin) the
// client's copy of the built-in model's robot.json. Sent explicitly, since
// the server fills in the built-in config only when the config is empty.
absl::StatusOr<calib::v1::RobotConfig> ConfigToMergeInto(const CreateFlags& flags) {
  if (!flags.config_path.empty()) return client::LoadRobotConfig(flags.config_path);
  if (flags.builtin.empty()) {
    return absl::InvalidArgumentError(
        "--manual-calibration with --mjcf needs --config: the robot's sensors to import into");
  }
  absl::StatusOr<BuiltinModelPaths> paths = FindBuiltinModel(flags.models_dir, flags.builtin);
  if (!paths.ok()) {
    return absl::Status(paths.status().code(),
                        absl::StrCat("--builtin ", flags.builtin,
                                     " with --manual-calibration: ", paths.status().message(),
                                     " (the client reads the model's config from --models-dir or "
                                     "$CALIB_MODELS_DIR; or pass --config)"));
  }
  return client::LoadRobotConfig(paths->config_path);
}

// Reads the calibration file and merges it into `config`. A refusal lists
// every problem and says which flags would get past each kind.
absl::StatusOr<formats::ShadowImportSummary> ImportManualCalibration(
    const CreateFlags& flags, calib::v1::RobotConfig& config) {
  absl::StatusOr<formats::ShadowCalibrationFile> file =
      formats::LoadShadowCalibration(flags.manual_calibration_path);
  if (!file.ok()) return file.status();
  // Warnings first, on stderr, so that they also reach a user of --json.
  for (const formats::ShadowWarning& warning : file->warnings) {
    std::cerr << "calibctl: warning: " << warning.message << "\n";
  }
  absl::StatusOr<formats::ShadowImportSummary> summary =
      formats::ImportShadowCalibration(*file, flags.import, config);
  if (summary.ok() || summary.status().code() != absl::StatusCode::kInvalidArgument) {
    return summary;
  }
  // The joints the refusal is about, as a --skip-joints value to copy.
  std::set<std::string> sensors,
      skipped(flags.import.skip_joints.begin(), flags.import.skip_joints.end());
  for (const calib::v1::JointSensor& s : config.sensors()) sensors.insert(s.joint());
  std::vector<std::string> blocking;
  auto block = [&](const std::string& joint) {
    if (skipped.count(joint) == 0 && absl::c_find(blocking, joint) == blocking.end()) {
      blocking.push_back(joint);
    }
  };
  bool repairable = false;
  for (const formats::ShadowTableDefect& d : file->defects) {
    repairable = repairable || formats::IsRepairable(d.kind);
    if (!formats::IsRepairable(d.kind) || !flags.import.repair_tables) block(d.joint);
  }
  for (const formats::ShadowJointTable& t : file->tables) {
    if (sensors.count(flags.import.joint_prefix + t.joint) == 0) {
      block(t.joint);
    } else if (flags.import.repair_tables && formats::RepairShadowTable(t).kept.size() < 2) {
      block(t.joint);
    }
  }
  std::string hint = "\nnothing was sent to the server. Fix the file, or:";
  if (repairable && !flags.import.repair_tables) {
    absl::StrAppend(&hint,
                    "\n  --repair-tables drops the fewest rows that make each table strictly "
                    "monotonic (and prints them)");
  }
  if (!blocking.empty()) {
    absl::StrAppend(&hint, "\n  --skip-joints ", absl::StrJoin(blocking, ","), " leaves ",
                    blocking.size() == 1 ? "that joint" : "those joints",
                    " out: the robot keeps its existing table for ",
                    blocking.size() == 1 ? "it" : "them");
  }
  return absl::InvalidArgumentError(absl::StrCat(summary.status().message(), hint));
}

void PrintImportSummary(const std::string& file, const formats::ShadowImportSummary& summary) {
  std::cout << "manual calibration from " << file << ":\n";
  auto line = [](const char* what, const std::vector<std::string>& joints) {
    if (joints.empty()) return;
    std::cout << "  " << what << " (" << joints.size() << "): " << absl::StrJoin(joints, " ")
              << "\n";
  };
  line("imported", summary.imported);
  line("kept the config's table", summary.kept_existing);
  line("skipped as asked", summary.skipped);
  for (const formats::ShadowRepair& repair : summary.repairs) {
    std::cout << "  repaired " << formats::FormatRepair(repair) << "\n";
  }
}

nlohmann::json PointsJson(const std::vector<formats::ShadowPoint>& points) {
  nlohmann::json rows = nlohmann::json::array();
  for (const formats::ShadowPoint& p : points) {
    rows.push_back({{"raw", p.raw}, {"angle_deg", p.angle_deg}, {"line", p.line}});
  }
  return rows;
}

// {"robot": <the Robot as `robot show --json`>, "manual_calibration_import":
// {file, imported, kept_existing, skipped, repairs, warnings}}.
void PrintCreateJson(const calib::v1::Robot& robot, const std::string& file,
                     const formats::ShadowImportSummary& summary) {
  google::protobuf::util::JsonPrintOptions options;
  options.preserve_proto_field_names = true;
  options.always_print_primitive_fields = true;
  std::string robot_json;
  (void)google::protobuf::util::MessageToJsonString(robot, &robot_json, options);
  nlohmann::json repairs = nlohmann::json::array();
  for (const formats::ShadowRepair& r : summary.repairs) {
    repairs.push_back({{"joint", r.joint},
                       {"line", r.line},
                       {"dropped", PointsJson(r.dropped)},
                       {"kept", PointsJson(r.kept)}});
  }
  nlohmann::json out = {{"robot", nlohmann::json::parse(robot_json, nullptr, false)},
                        {"manual_calibration_import",
                         {{"file", file},
                          {"imported", summary.imported},
                          {"kept_existing", summary.kept_existing},
                          {"skipped", summary.skipped},
                          {"repairs", repairs},
                          {"warnings", summary.warnings}}}};
  std::cout << out.dump(2) << "\n";
}

absl::Status RunCreate(CommandContext& ctx, const CreateFlags& flags) {
  calib::v1::CreateRobotRequest request;
  // The id, also when given as a full name.
  absl::string_view robot_id = flags.robot_id;
  absl::ConsumePrefix(&robot_id, "robots/");
  request.set_robot_id(std::string(robot_id));
  request.set_request_id(flags.request_id);
  calib::v1::Robot* robot = request.mutable_robot();
  robot->set_display_name(flags.display_name);
  if (flags.builtin.empty() == flags.mjcf_path.empty()) {
    return absl::InvalidArgumentError("give exactly one of --builtin NAME and --mjcf FILE");
  }
  if (!flags.builtin.empty()) {
    robot->set_builtin_model(flags.builtin);
  } else {
    if (absl::Status s = client::SetMjcfModel(flags.mjcf_path, robot); !s.ok()) return s;
  }
  std::optional<formats::ShadowImportSummary> imported;
  if (!flags.manual_calibration_path.empty()) {
    // Everything is checked before the server is contacted.
    absl::StatusOr<calib::v1::RobotConfig> config = ConfigToMergeInto(flags);
    if (!config.ok()) return config.status();
    absl::StatusOr<formats::ShadowImportSummary> summary = ImportManualCalibration(flags, *config);
    if (!summary.ok()) return summary.status();
    imported = *std::move(summary);
    *robot->mutable_config() = *std::move(config);
  } else if (!flags.config_path.empty()) {
    absl::StatusOr<calib::v1::RobotConfig> config = client::LoadRobotConfig(flags.config_path);
    if (!config.ok()) return config.status();
    *robot->mutable_config() = *std::move(config);
  }

  absl::StatusOr<client::Connection*> connection = ctx.Connect();
  if (!connection.ok()) return connection.status();
  grpc::ClientContext context;
  ctx.Prepare(&context);
  calib::v1::Robot created;
  absl::Status status =
      client::ToAbslStatus((*connection)->calib().CreateRobot(&context, request, &created));
  if (!status.ok()) return status;
  if (ctx.flags.json && imported.has_value()) {
    PrintCreateJson(created, flags.manual_calibration_path, *imported);
  } else if (ctx.flags.json) {
    PrintJson(created);
  } else {
    if (imported.has_value()) PrintImportSummary(flags.manual_calibration_path, *imported);
    std::cout << "created " << created.name() << " (" << created.model_summary().joints()
              << " joints, " << created.config().sensors_size() << " sensors, "
              << created.config().markers_size() << " markers; model snapshot "
              << created.model_snapshot().sha256().substr(0, 12) << ", "
              << created.model_snapshot().files_size() << " files)\n";
  }
  return absl::OkStatus();
}

absl::Status RunList(CommandContext& ctx) {
  absl::StatusOr<client::Connection*> connection = ctx.Connect();
  if (!connection.ok()) return connection.status();
  // All pages, so that scripts see every robot.
  calib::v1::ListRobotsResponse all;
  calib::v1::ListRobotsRequest request;
  request.set_page_size(1000);
  do {
    grpc::ClientContext context;
    ctx.Prepare(&context);
    calib::v1::ListRobotsResponse page;
    absl::Status status =
        client::ToAbslStatus((*connection)->calib().ListRobots(&context, request, &page));
    if (!status.ok()) return status;
    for (calib::v1::Robot& robot : *page.mutable_robots()) *all.add_robots() = std::move(robot);
    request.set_page_token(page.next_page_token());
  } while (!request.page_token().empty());

  if (ctx.flags.json) {
    PrintJson(all);
    return absl::OkStatus();
  }
  if (all.robots_size() == 0) {
    std::cout << "no robots (create one: calibctl robot create ROBOT_ID --builtin shadow_hand)\n";
    return absl::OkStatus();
  }
  Table table({"NAME", "DISPLAY NAME", "MODEL", "JOINTS", "SENSORS", "MARKERS", "CREATED"});
  for (const calib::v1::Robot& robot : all.robots()) {
    table.AddRow({robot.name(), robot.display_name(),
                  robot.has_builtin_model() ? robot.builtin_model() : "mjcf",
                  absl::StrCat(robot.model_summary().joints()),
                  absl::StrCat(robot.config().sensors_size()),
                  absl::StrCat(robot.config().markers_size()), FormatTime(robot.create_time())});
  }
  table.Print(std::cout);
  return absl::OkStatus();
}

absl::Status RunShow(CommandContext& ctx, const std::string& robot_arg) {
  absl::StatusOr<std::string> name = client::RobotName(robot_arg);
  if (!name.ok()) return name.status();
  absl::StatusOr<client::Connection*> connection = ctx.Connect();
  if (!connection.ok()) return connection.status();
  grpc::ClientContext context;
  ctx.Prepare(&context);
  calib::v1::GetRobotRequest request;
  request.set_name(*name);
  calib::v1::Robot robot;
  absl::Status status =
      client::ToAbslStatus((*connection)->calib().GetRobot(&context, request, &robot));
  if (!status.ok()) return status;
  if (ctx.flags.json) {
    PrintJson(robot);
  } else {
    PrintRobot(robot);
  }
  return absl::OkStatus();
}

absl::Status RunDelete(CommandContext& ctx, const std::string& robot_arg, bool force) {
  absl::StatusOr<std::string> name = client::RobotName(robot_arg);
  if (!name.ok()) return name.status();
  absl::StatusOr<client::Connection*> connection = ctx.Connect();
  if (!connection.ok()) return connection.status();
  grpc::ClientContext context;
  ctx.Prepare(&context);
  calib::v1::DeleteRobotRequest request;
  request.set_name(*name);
  request.set_force(force);
  google::protobuf::Empty empty;
  absl::Status status =
      client::ToAbslStatus((*connection)->calib().DeleteRobot(&context, request, &empty));
  if (!status.ok()) return status;
  if (ctx.flags.json) {
    PrintJson(empty);
  } else {
    std::cout << "deleted " << *name << (force ? " and its sessions" : "") << "\n";
  }
  return absl::OkStatus();
}

}  // namespace

void AddRobotCommands(CLI::App& app, CommandContext& ctx) {
  CLI::App* robot = app.add_subcommand("robot", "Create, list, show and delete robots.");
  robot->require_subcommand(1);
  SetExample(robot, "  calibctl robot list");

  auto create_flags = std::make_shared<CreateFlags>();
  create_flags->models_dir = CALIB_DEFAULT_MODELS_DIR;
  if (const char* env = std::getenv("CALIB_MODELS_DIR")) create_flags->models_dir = env;
  CLI::App* create = robot->add_subcommand(
      "create", "Create a robot from a built-in model or an MJCF file (admin token).");
  create
      ->add_option("ROBOT_ID", create_flags->robot_id,
                   "1-63 chars of [a-z0-9-], starting with a letter")
      ->required();
  CLI::Option* builtin = create->add_option("--builtin", create_flags->builtin,
                                            "built-in model under models/, e.g. shadow_hand");
  CLI::Option* mjcf =
      create->add_option("--mjcf", create_flags->mjcf_path,
                         "MJCF model file to upload, with every file it refers to (includes, "
                         "meshes, textures, height fields, skins; models/README.md)")
          ->check(CLI::ExistingFile);
  builtin->excludes(mjcf);
  create
      ->add_option("--config", create_flags->config_path,
                   "RobotConfig as .json or .yaml (sensors, markers, extensions, fingertips); "
                   "default for --builtin: the model's own config")
      ->check(CLI::ExistingFile);
  CLI::Option* manual =
      create
          ->add_option("--manual-calibration", create_flags->manual_calibration_path,
                       "Shadow calibration.yaml: its jig tables replace the config's manual "
                       "tables for the joints it lists (checked before anything is sent)")
          ->check(CLI::ExistingFile);
  create
      ->add_flag("--repair-tables", create_flags->import.repair_tables,
                 "drop the fewest rows that make each defective table strictly monotonic, and "
                 "print them")
      ->needs(manual);
  create
      ->add_option("--skip-joints", create_flags->import.skip_joints,
                   "joints of the file to leave out (they keep the config's table), e.g. "
                   "FFJ1,MFJ1")
      ->delimiter(',')
      ->needs(manual);
  create
      ->add_option("--joint-prefix", create_flags->import.joint_prefix,
                   "prepended to the file's joint names to match the robot's, e.g. rh_")
      ->needs(manual);
  create
      ->add_option("--models-dir", create_flags->models_dir,
                   "where the client finds a built-in model's config to merge into")
      ->capture_default_str();
  create->add_option("--display-name", create_flags->display_name, "human-readable name");
  create->add_option("--request-id", create_flags->request_id,
                     "idempotency key: retrying with the same id returns the first result");
  SetExample(create,
             "  calibctl robot create hand-1 --builtin shadow_hand\n"
             "  calibctl robot create hand-2 --mjcf hand.xml --config hand.yaml "
             "--display-name 'Lab hand'\n"
             "  calibctl robot create hand-3 --builtin shadow_hand "
             "--manual-calibration calibration.yaml --repair-tables --skip-joints FFJ1,MFJ1");
  create->callback([&ctx, create_flags] {
    ctx.action = [&ctx, create_flags] { return RunCreate(ctx, *create_flags); };
  });

  CLI::App* list = robot->add_subcommand("list", "List all robots.");
  SetExample(list, "  calibctl robot list\n  calibctl --json robot list | jq -r '.robots[].name'");
  list->callback([&ctx] { ctx.action = [&ctx] { return RunList(ctx); }; });

  auto show_robot = std::make_shared<std::string>();
  CLI::App* show =
      robot->add_subcommand("show", "Show a robot: model, sensors, markers, extensions.");
  show->add_option("ROBOT", *show_robot, "hand-1 or robots/hand-1")->required();
  SetExample(show, "  calibctl robot show hand-1");
  show->callback([&ctx, show_robot] {
    ctx.action = [&ctx, show_robot] { return RunShow(ctx, *show_robot); };
  });

  auto delete_robot = std::make_shared<std::string>();
  auto force = std::make_shared<bool>(false);
  CLI::App* del = robot->add_subcommand("delete", "Delete a robot (admin token).");
  del->add_option("ROBOT", *delete_robot, "hand-1 or robots/hand-1")->required();
  del->add_flag("--force", *force, "also delete its sessions and their samples");
  SetExample(del, "  calibctl robot delete hand-1 --force");
  del->callback([&ctx, delete_robot, force] {
    ctx.action = [&ctx, delete_robot, force] { return RunDelete(ctx, *delete_robot, *force); };
  });
}

}  // namespace calib::calibctl
