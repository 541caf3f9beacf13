// calibctl calibration list|show|cancel|export and calibctl validate (the
// report they print is in calibration_report.cc; activate and history are in
// active_calibration_commands.cc).

#include "client/calibration_commands.h"

#include <CLI/CLI.hpp>
#include <algorithm>
#include <cmath>
#include <fstream>
#include <iostream>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "calib/pipeline/stage_proto.h"

namespace calib::calibctl {
namespace {

using calib::v1::Calibration;

absl::StatusOr<Calibration> GetCalibration(CommandContext& ctx, client::Connection& connection,
                                           const std::string& name) {
  grpc::ClientContext context;
  ctx.Prepare(&context);
  calib::v1::GetCalibrationRequest request;
  request.set_name(name);
  Calibration calibration;
  absl::Status status =
      client::ToAbslStatus(connection.calib().GetCalibration(&context, request, &calibration));
  if (!status.ok()) return status;
  return calibration;
}

absl::Status RunShow(CommandContext& ctx, const std::string& arg) {
  absl::StatusOr<std::string> name = CalibrationName(arg);
  if (!name.ok()) return name.status();
  absl::StatusOr<client::Connection*> connection = ctx.Connect();
  if (!connection.ok()) return connection.status();
  absl::StatusOr<Calibration> calibration = GetCalibration(ctx, **connection, *name);
  if (!calibration.ok()) return calibration.status();
  return PrintCalibrationReport(ctx, **connection, *calibration);
}

absl::Status RunList(CommandContext& ctx, const std::string& robot_arg, const std::string& state) {
  absl::StatusOr<std::string> parent = client::RobotName(robot_arg);
  if (!parent.ok()) return parent.status();
  calib::v1::ListCalibrationsRequest request;
  request.set_parent(*parent);
  request.set_page_size(1000);
  if (!state.empty()) {
    Calibration::State value;
    if (!Calibration::State_Parse(absl::AsciiStrToUpper(state), &value)) {
      return absl::InvalidArgumentError(absl::StrCat("--state ", state, ": not a state"));
    }
    request.set_state(value);
  }
  absl::StatusOr<client::Connection*> connection = ctx.Connect();
  if (!connection.ok()) return connection.status();
  calib::v1::ListCalibrationsResponse all;
  do {
    grpc::ClientContext context;
    ctx.Prepare(&context);
    calib::v1::ListCalibrationsResponse page;
    absl::Status status =
        client::ToAbslStatus((*connection)->calib().ListCalibrations(&context, request, &page));
    if (!status.ok()) return status;
    for (Calibration& c : *page.mutable_calibrations()) *all.add_calibrations() = std::move(c);
    request.set_page_token(page.next_page_token());
  } while (!request.page_token().empty());

  if (ctx.flags.json) {
    PrintJson(all);
    return absl::OkStatus();
  }
  if (all.calibrations_size() == 0) {
    std::cout << "no " << (state.empty() ? "" : absl::AsciiStrToLower(state) + " ")
              << "calibrations in " << *parent << "\n";
    return absl::OkStatus();
  }
  Table table({"NAME", "STATE", "STAGE", "PROGRESS", "ATTEMPTS", "CREATED", "RESULT"});
  for (const Calibration& c : all.calibrations()) {
    table.AddRow({c.name(), StateName(c.state()),
                  std::string(pipeline::StageProtoName(c.current_stage())), Percent(c.progress()),
                  absl::StrCat(c.attempts()), FormatTime(c.create_time()), ResultColumn(c)});
  }
  table.Print(std::cout);
  return absl::OkStatus();
}

absl::Status RunCancel(CommandContext& ctx, const std::string& arg) {
  absl::StatusOr<std::string> name = CalibrationName(arg);
  if (!name.ok()) return name.status();
  absl::StatusOr<client::Connection*> connection = ctx.Connect();
  if (!connection.ok()) return connection.status();
  grpc::ClientContext context;
  ctx.Prepare(&context);
  calib::v1::CancelCalibrationRequest request;
  request.set_name(*name);
  Calibration c;
  absl::Status status =
      client::ToAbslStatus((*connection)->calib().CancelCalibration(&context, request, &c));
  if (!status.ok()) return status;
  if (ctx.flags.json) {
    PrintJson(c);
  } else if (c.state() == Calibration::CANCELLED) {
    std::cout << "cancelled " << c.name() << "\n";
  } else if (c.state() == Calibration::RUNNING || c.state() == Calibration::QUEUED) {
    // A running job is stopped by its worker, at its next progress report.
    std::cout << "cancel requested: " << c.name() << " is " << StateName(c.state()) << " (stage "
              << pipeline::StageProtoName(c.current_stage())
              << ") and stops at its next progress report\n";
  } else {
    std::cout << c.name() << " already " << StateName(c.state()) << ": nothing to cancel\n";
  }
  return absl::OkStatus();
}

struct ExportFlags {
  std::string calibration;
  std::string format;
  std::string out;
  double max_error_deg = 0.05;
  bool max_error_given = false;
};

absl::Status WriteFile(const std::string& path, const std::string& content) {
  std::ofstream file(path, std::ios::binary | std::ios::trunc);
  if (!file) return absl::PermissionDeniedError(absl::StrCat(path, ": cannot open for writing"));
  file << content;
  file.close();
  if (!file) return absl::DataLossError(absl::StrCat(path, ": write failed"));
  return absl::OkStatus();
}

absl::Status RunExport(CommandContext& ctx, const ExportFlags& flags) {
  absl::StatusOr<std::string> name = CalibrationName(flags.calibration);
  if (!name.ok()) return name.status();
  calib::v1::ExportCalibrationRequest request;
  request.set_name(*name);
  if (flags.format == "json") {
    request.set_format(calib::v1::ExportCalibrationRequest::JSON);
  } else if (flags.format == "shadow-yaml") {
    request.set_format(calib::v1::ExportCalibrationRequest::SHADOW_YAML);
    request.set_max_interpolation_error_deg(flags.max_error_deg);
  } else if (flags.format == "mjcf") {
    request.set_format(calib::v1::ExportCalibrationRequest::MJCF);
  } else {
    request.set_format(calib::v1::ExportCalibrationRequest::PAPER);
  }
  if (flags.max_error_given && flags.format != "shadow-yaml") {
    return absl::InvalidArgumentError("--max-error-deg applies to --format shadow-yaml only");
  }
  absl::StatusOr<client::Connection*> connection = ctx.Connect();
  if (!connection.ok()) return connection.status();
  grpc::ClientContext context;
  ctx.Prepare(&context);
  calib::v1::ExportCalibrationResponse response;
  absl::Status status =
      client::ToAbslStatus((*connection)->calib().ExportCalibration(&context, request, &response));
  if (!status.ok()) return status;

  if (flags.out == "-") {
    std::cout << response.content();
    return absl::OkStatus();
  }
  const std::string path = flags.out.empty() ? response.file_name() : flags.out;
  if (path.empty()) return absl::InternalError("the server suggested no file name; give --out");
  if (absl::Status written = WriteFile(path, response.content()); !written.ok()) return written;
  if (ctx.flags.json) {
    // The content is in the file; file_name says where.
    response.clear_content();
    response.set_file_name(path);
    PrintJson(response);
    return absl::OkStatus();
  }
  std::cout << "wrote " << path << " ("
            << FormatBytes(static_cast<int64_t>(response.content().size())) << ")\n";
  if (request.format() == calib::v1::ExportCalibrationRequest::SHADOW_YAML) {
    std::cout << absl::StrFormat(
        "  max table points: %d (the longest joint table)\n"
        "  max interpolation error: %.4f deg (bound %g deg)\n",
        response.max_table_points(), response.max_interpolation_error_deg(), flags.max_error_deg);
  }
  return absl::OkStatus();
}

struct ValidateFlags {
  std::string calibration;
  std::string session;
  std::optional<double> clock_offset_ms;
};

absl::Status RunValidate(CommandContext& ctx, const ValidateFlags& flags) {
  absl::StatusOr<std::string> name = CalibrationName(flags.calibration);
  if (!name.ok()) return name.status();
  const std::string robot = name->substr(0, name->find("/calibrations/"));
  absl::StatusOr<std::string> session = SessionOfRobot(robot, flags.session);
  if (!session.ok()) return session.status();
  calib::v1::ValidateCalibrationRequest request;
  request.set_calibration(*name);
  request.set_session(*session);
  if (flags.clock_offset_ms) request.set_clock_offset_s(*flags.clock_offset_ms / 1e3);
  absl::StatusOr<client::Connection*> connection = ctx.Connect();
  if (!connection.ok()) return connection.status();
  // The loop test replays the whole session: allow it more than one call's
  // usual deadline.
  grpc::ClientContext context;
  client::SetTimeout(&context, absl::Seconds(std::max(ctx.flags.timeout_s, 300.0)));
  calib::v1::LoopTestResult result;
  absl::Status status =
      client::ToAbslStatus((*connection)->calib().ValidateCalibration(&context, request, &result));
  if (!status.ok()) return status;
  if (ctx.flags.json) {
    PrintJson(result);
    return absl::OkStatus();
  }
  std::cout << "loop test of " << *name << " on " << result.session() << " (" << result.thumb()
            << " against " << result.finger() << "), fingertip contact error in mm:\n";
  Table table({"  SESSION", "TIPS", "TABLES", "FRAMES", "MEAN", "MEDIAN", "P95", "MAX"});
  // The tables tested: the calibration's id, or "manual".
  AddLoopRows(table, result, "  ", name->substr(name->rfind('/') + 1));
  table.Print(std::cout);
  return absl::OkStatus();
}

const char kCalibrationHelp[] =
    "hand-1/cal-1, robots/hand-1/calibrations/cal-1, or hand-1 (its active calibration)";

}  // namespace

void AddClockOffsetOption(CLI::App* command, std::optional<double>* clock_offset_ms,
                          const std::string& help) {
  command
      ->add_option_function<double>(
          "--clock-offset-ms", [clock_offset_ms](double value) { *clock_offset_ms = value; }, help)
      // The server's bound (10 s) and NaN, refused here as a usage error
      // naming the flag rather than by the server naming the proto field.
      ->check(CLI::Validator(
          [](std::string& text) -> std::string {
            double value = 0;
            if (!CLI::detail::lexical_cast(text, value) || !(std::abs(value) <= 10000)) {
              return "must be a number of milliseconds within -10000..10000, got " + text;
            }
            return "";
          },
          "MS"));
}

absl::StatusOr<std::string> CalibrationName(absl::string_view text) {
  std::vector<absl::string_view> parts = absl::StrSplit(text, '/');
  auto valid = [](absl::string_view s) { return !s.empty(); };
  if (parts.size() == 4 && parts[0] == "robots" && parts[2] == "calibrations" && valid(parts[1]) &&
      valid(parts[3])) {
    return std::string(text);
  }
  if (parts.size() == 2 && valid(parts[0]) && valid(parts[1])) {
    return absl::StrCat("robots/", parts[0], "/calibrations/", parts[1]);
  }
  // A robot alone: its active calibration.
  if (parts.size() == 1 && valid(parts[0])) {
    return absl::StrCat("robots/", parts[0], "/calibrations/active");
  }
  return absl::InvalidArgumentError(
      absl::StrCat("calibration '", text,
                   "': expected ROBOT/CALIBRATION or robots/ROBOT/calibrations/CALIBRATION, e.g. "
                   "hand-1/cal-1"));
}

absl::StatusOr<std::string> SessionOfRobot(const std::string& robot_name, absl::string_view text) {
  if (!text.empty() && !absl::StrContains(text, '/')) {
    return absl::StrCat(robot_name, "/sessions/", text);
  }
  return client::SessionName(text);
}

void AddCalibrationCommands(CLI::App& app, CommandContext& ctx) {
  CLI::App* group = app.add_subcommand(
      "calibration",
      "List, show, cancel, export and activate calibrations, and the robot's history of active "
      "ones (see also calibrate, validate).");
  group->require_subcommand(1);
  SetExample(group, "  calibctl calibration list hand-1\n  calibctl calibration show hand-1/cal-1");

  auto robot = std::make_shared<std::string>();
  auto state = std::make_shared<std::string>();
  CLI::App* list = group->add_subcommand("list", "List the calibrations of a robot.");
  list->add_option("ROBOT", *robot, "hand-1 or robots/hand-1")->required();
  list->add_option("--state", *state, "only calibrations in this state")
      ->check(CLI::IsMember({"queued", "running", "succeeded", "failed", "cancelled"},
                            CLI::ignore_case));
  SetExample(list, "  calibctl calibration list hand-1 --state succeeded");
  list->callback([&ctx, robot, state] {
    ctx.action = [&ctx, robot, state] { return RunList(ctx, *robot, *state); };
  });

  auto show_name = std::make_shared<std::string>();
  CLI::App* show = group->add_subcommand(
      "show",
      "Show a calibration: state, stage, times, summary; when it succeeded also the per-joint "
      "results, the loop test per session, the mocap transform, the marker residual and the "
      "warnings.");
  show->add_option("CALIBRATION", *show_name, kCalibrationHelp)->required();
  SetExample(show,
             "  calibctl calibration show hand-1/cal-1\n"
             "  calibctl --json calibration show robots/hand-1/calibrations/cal-1 | jq .result");
  show->callback(
      [&ctx, show_name] { ctx.action = [&ctx, show_name] { return RunShow(ctx, *show_name); }; });

  auto cancel_name = std::make_shared<std::string>();
  CLI::App* cancel = group->add_subcommand(
      "cancel",
      "Cancel a queued or running calibration (a running one stops at its next progress report).");
  cancel->add_option("CALIBRATION", *cancel_name, kCalibrationHelp)->required();
  SetExample(cancel, "  calibctl calibration cancel hand-1/cal-1");
  cancel->callback([&ctx, cancel_name] {
    ctx.action = [&ctx, cancel_name] { return RunCancel(ctx, *cancel_name); };
  });

  auto ex = std::make_shared<ExportFlags>();
  CLI::App* exp = group->add_subcommand(
      "export",
      "Write a succeeded calibration to a file: calib JSON, Shadow calibration.yaml, "
      "the paper's parameter form, or the robot's MJCF with the identified kinematic "
      "corrections.");
  exp->add_option("CALIBRATION", ex->calibration, kCalibrationHelp)->required();
  exp->add_option("--format", ex->format,
                  "json: calib's schema (docs/export.md); shadow-yaml: Shadow calibration.yaml "
                  "tables; paper: curve coefficients and corrections; mjcf: the robot's MJCF with "
                  "the corrected body positions and joint axes")
      ->required()
      ->check(CLI::IsMember({"json", "shadow-yaml", "paper", "mjcf"}));
  exp->add_option("--out", ex->out,
                  "file to write; default: the server's name (CAL.json, calibration.yaml, "
                  "CAL.paper.yaml, ROBOT_corrected.xml) in the current directory; '-': stdout");
  exp->add_option_function<double>(
         "--max-error-deg",
         [ex](double value) {
           ex->max_error_deg = value;
           ex->max_error_given = true;
         },
         "shadow-yaml: bound on the table's interpolation error, degrees (default 0.05)")
      ->check(CLI::Range(0.001, 5.0));
  SetExample(
      exp,
      "  calibctl calibration export hand-1/cal-1 --format shadow-yaml --max-error-deg 0.02\n"
      "  calibctl calibration export hand-1/cal-1 --format json --out cal-1.json\n"
      "  calibctl calibration export hand-1/cal-1 --format mjcf");
  exp->callback([&ctx, ex] { ctx.action = [&ctx, ex] { return RunExport(ctx, *ex); }; });

  auto va = std::make_shared<ValidateFlags>();
  CLI::App* validate = app.add_subcommand(
      "validate",
      "Run the fingertip loop test of a calibration (or of the robot's manual tables, "
      "ROBOT/manual) on a loop-closure session; prints the contact error in mm.");
  validate
      ->add_option("CALIBRATION", va->calibration,
                   "hand-1/cal-1, robots/hand-1/calibrations/cal-1, or hand-1/manual")
      ->required();
  validate
      ->add_option("--session", va->session,
                   "LOOP_CLOSURE session of the same robot: lc1, hand-1/lc1 or "
                   "robots/hand-1/sessions/lc1")
      ->required();
  AddClockOffsetOption(validate, &va->clock_offset_ms,
                       "sensor - mocap clock offset; default: the calibration's (0 for manual)");
  SetExample(validate,
             "  calibctl validate hand-1/cal-1 --session lc1\n"
             "  calibctl validate hand-1/manual --session lc1   # the manual tables, to compare");
  validate->callback([&ctx, va] { ctx.action = [&ctx, va] { return RunValidate(ctx, *va); }; });

  AddActiveCalibrationCommands(group, ctx);
}

}  // namespace calib::calibctl
