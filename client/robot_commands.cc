// calibctl robot create|list|show|delete.

#include <CLI/CLI.hpp>
#include <iostream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/strip.h"
#include "client/cli_common.h"
#include "client/config_file.h"
#include "client/csv.h"

namespace calib::calibctl {
namespace {

struct CreateFlags {
  std::string robot_id;
  std::string builtin;
  std::string mjcf_path;
  std::string config_path;
  std::string display_name;
  std::string request_id;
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
  std::cout << "  created:    " << FormatTime(robot.create_time()) << "\n";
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
    absl::StatusOr<std::string> mjcf = client::ReadFileToString(flags.mjcf_path);
    if (!mjcf.ok()) return mjcf.status();
    robot->set_mjcf(*std::move(mjcf));
  }
  if (!flags.config_path.empty()) {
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
  if (ctx.flags.json) {
    PrintJson(created);
  } else {
    std::cout << "created " << created.name() << " (" << created.model_summary().joints()
              << " joints, " << created.config().sensors_size() << " sensors, "
              << created.config().markers_size() << " markers)\n";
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
  CLI::App* create = robot->add_subcommand(
      "create", "Create a robot from a built-in model or an MJCF file (admin token).");
  create
      ->add_option("ROBOT_ID", create_flags->robot_id,
                   "1-63 chars of [a-z0-9-], starting with a letter")
      ->required();
  CLI::Option* builtin = create->add_option("--builtin", create_flags->builtin,
                                            "built-in model under models/, e.g. shadow_hand");
  CLI::Option* mjcf =
      create->add_option("--mjcf", create_flags->mjcf_path, "MJCF model file to upload")
          ->check(CLI::ExistingFile);
  builtin->excludes(mjcf);
  create
      ->add_option("--config", create_flags->config_path,
                   "RobotConfig as .json or .yaml (sensors, markers, extensions, fingertips); "
                   "default for --builtin: the model's own config")
      ->check(CLI::ExistingFile);
  create->add_option("--display-name", create_flags->display_name, "human-readable name");
  create->add_option("--request-id", create_flags->request_id,
                     "idempotency key: retrying with the same id returns the first result");
  SetExample(create,
             "  calibctl robot create hand-1 --builtin shadow_hand\n"
             "  calibctl robot create hand-2 --mjcf hand.xml --config hand.yaml "
             "--display-name 'Lab hand'");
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
