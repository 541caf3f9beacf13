// calibctl: the command-line client of calibd.
//
//   calibctl [--server HOST:PORT] [--token T | --token-file F] [--json] COMMAND ...
//
// Commands: robot {create,list,show,delete}, session {create,list,show,seal,
// delete}, upload, download, calibrate, calibration {list,show,cancel,export},
// validate, report, health, simulate. See `calibctl COMMAND --help`.

#include <CLI/CLI.hpp>
#include <iostream>

#include "absl/strings/str_cat.h"
#include "client/calibration_commands.h"
#include "client/cli_common.h"
#include "client/report_command.h"

namespace calib::calibctl {
namespace {

constexpr char kVersion[] = "calibctl 0.1.0";

// grpc.health.v1 Check. Exit 0 when SERVING, 1 otherwise (any failure too),
// so it fits a Docker HEALTHCHECK. Needs no token.
absl::Status RunHealth(CommandContext& ctx, const std::string& service) {
  ctx.failure_exit_code = 1;
  ctx.flags.connection.no_token = true;
  absl::StatusOr<client::Connection*> connection = ctx.Connect();
  if (!connection.ok()) return connection.status();
  grpc::ClientContext context;
  ctx.Prepare(&context);
  grpc::health::v1::HealthCheckRequest request;
  request.set_service(service);
  grpc::health::v1::HealthCheckResponse response;
  absl::Status status =
      client::ToAbslStatus((*connection)->health().Check(&context, request, &response));
  if (!status.ok()) return status;
  if (ctx.flags.json) {
    PrintJson(response);
  } else {
    std::cout << grpc::health::v1::HealthCheckResponse::ServingStatus_Name(response.status())
              << "\n";
  }
  if (response.status() != grpc::health::v1::HealthCheckResponse::SERVING) {
    return absl::UnavailableError(
        absl::StrCat(ctx.options()->server, " is ",
                     grpc::health::v1::HealthCheckResponse::ServingStatus_Name(response.status())));
  }
  return absl::OkStatus();
}

void AddHealthCommand(CLI::App& app, CommandContext& ctx) {
  auto service = std::make_shared<std::string>();
  CLI::App* health = app.add_subcommand(
      "health",
      "Check that the server is serving (grpc.health.v1; no token needed). Exits 0 when "
      "SERVING, 1 otherwise.");
  health->add_option("--service", *service, "service to check; empty: the whole server");
  SetExample(health,
             "  calibctl --server localhost:50051 health\n"
             "  HEALTHCHECK CMD calibctl health --timeout 3 || exit 1");
  health->callback(
      [&ctx, service] { ctx.action = [&ctx, service] { return RunHealth(ctx, *service); }; });
}

int Main(int argc, char** argv) {
  CommandContext ctx;
  CLI::App app{"calibctl: command-line client of calibd, the robot hand calibration service."};
  app.set_version_flag("--version", kVersion);
  app.require_subcommand(1);
  // Global flags may also come after the subcommand: `calibctl robot list --json`.
  app.fallthrough();
  client::ConnectionFlags& connection = ctx.flags.connection;
  app.add_option("--server", connection.server,
                 "HOST:PORT of calibd (default: $CALIB_SERVER, config, localhost:50051)");
  // A function, not a string: `--token ""` is given (and refused), not absent.
  app.add_option_function<std::string>(
      "--token", [&connection](const std::string& token) { connection.token = token; },
      "bearer token (default: --token-file, $CALIB_TOKEN, $CALIB_TOKEN_FILE, config)");
  app.add_option("--token-file", connection.token_file, "file holding the bearer token");
  app.add_option("--ca-cert", connection.ca_cert,
                 "PEM root certificate: connect with TLS (default: $CALIB_CA_CERT, config)");
  app.add_flag("--json", ctx.flags.json, "print results as JSON (proto field names)");
  app.add_option("--timeout", ctx.flags.timeout_s, "deadline of each call, seconds")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.footer(absl::StrCat(
      "\nConfig file: ", client::ConfigFilePath(),
      " (YAML keys: server, token, token_file, ca_cert;\n$CALIB_CONFIG overrides the path).\n"
      "Exit status: 0 ok, 1 health check failed, 2 usage error (flags, token, config file),\n"
      "10+N gRPC status code N\n"
      "(13 INVALID_ARGUMENT, 15 NOT_FOUND, 16 ALREADY_EXISTS, 17 PERMISSION_DENIED,\n"
      "19 FAILED_PRECONDITION, 24 UNAVAILABLE, 26 UNAUTHENTICATED).\n\n"
      "Example:\n"
      "  export CALIB_TOKEN=$(cat /var/lib/calib/calib.db.admin-token)\n"
      "  calibctl robot create hand-1 --builtin shadow_hand\n"
      "  calibctl session create hand-1 s1 --kind tracking\n"
      "  calibctl upload hand-1/s1 --mocap mocap.csv --sensors sensors.csv --seal\n"
      "  calibctl session show hand-1/s1"));

  AddRobotCommands(app, ctx);
  AddSessionCommands(app, ctx);
  AddTransferCommands(app, ctx);
  AddCalibrateCommand(app, ctx);
  AddCalibrationCommands(app, ctx);
  AddReportCommand(app, ctx);
  AddHealthCommand(app, ctx);
  AddSimulateCommand(app, ctx);

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // --help and --version exit 0; every usage error exits kExitUsage.
    const int code = app.exit(e);
    return code == 0 ? 0 : kExitUsage;
  }
  if (!ctx.action) return kExitUsage;

  // The library reports errors as statuses; this only guards against a
  // stray exception from a dependency ending the process without a message.
  absl::Status status;
  try {
    status = ctx.action();
  } catch (const std::exception& e) {
    status = absl::InternalError(absl::StrCat("unexpected exception: ", e.what()));
  }
  if (status.ok()) return 0;
  std::cerr << FormatError(status, ctx.options()) << "\n";
  return ctx.failure_exit_code.value_or(ExitCodeFor(status));
}

}  // namespace
}  // namespace calib::calibctl

int main(int argc, char** argv) { return calib::calibctl::Main(argc, argv); }
