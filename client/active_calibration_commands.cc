// calibctl calibration activate|history|diff: which calibration a robot's
// driver should load (SetActiveCalibration), the record of every change, and
// how two calibrations differ joint by joint (CompareCalibrations).
#include <CLI/CLI.hpp>
#include <iostream>
#include <memory>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "client/calibration_commands.h"

namespace calib::calibctl {
namespace {

struct ActivateFlags {
  std::string calibration;
  std::string reason;
};

// "robots/hand-1/calibrations/cal-1" -> "cal-1"; "" -> "none (manual tables)".
std::string Short(const std::string& name) {
  return name.empty() ? "none (manual tables)" : name.substr(name.rfind('/') + 1);
}

absl::Status RunActivate(CommandContext& ctx, const ActivateFlags& flags) {
  absl::StatusOr<std::string> name = CalibrationName(flags.calibration);
  if (!name.ok()) return name.status();
  if (flags.calibration.find('/') == std::string::npos) {
    return absl::InvalidArgumentError(absl::StrCat(
        "calibration '", flags.calibration,
        "': name the calibration to activate, e.g. hand-1/cal-1 (or hand-1/manual for none)"));
  }
  calib::v1::SetActiveCalibrationRequest request;
  request.set_robot(name->substr(0, name->find("/calibrations/")));
  request.set_calibration(*name);
  request.set_reason(flags.reason);
  absl::StatusOr<client::Connection*> connection = ctx.Connect();
  if (!connection.ok()) return connection.status();
  grpc::ClientContext context;
  ctx.Prepare(&context);
  calib::v1::ActiveCalibrationChange change;
  absl::Status status = client::ToAbslStatus(
      (*connection)->calib().SetActiveCalibration(&context, request, &change));
  if (!status.ok()) return status;
  if (ctx.flags.json) {
    PrintJson(change);
    return absl::OkStatus();
  }
  // Setting the active one again records nothing: the answer is the change
  // that made it active.
  if (!change.recorded() && change.change_id() > 0) {
    std::cout << request.robot() << ": " << Short(change.to_calibration())
              << " is already active (since change " << change.change_id() << " at "
              << FormatTime(change.time()) << ")\n";
    return absl::OkStatus();
  }
  std::cout << request.robot() << ": active calibration " << Short(change.to_calibration());
  if (change.change_id() > 0) {
    std::cout << " (was " << Short(change.from_calibration()) << "; change " << change.change_id()
              << " at " << FormatTime(change.time()) << ")";
  }
  std::cout << "\n";
  return absl::OkStatus();
}

absl::Status RunHistory(CommandContext& ctx, const std::string& robot_arg) {
  absl::StatusOr<std::string> robot = client::RobotName(robot_arg);
  if (!robot.ok()) return robot.status();
  absl::StatusOr<client::Connection*> connection = ctx.Connect();
  if (!connection.ok()) return connection.status();
  grpc::ClientContext context;
  ctx.Prepare(&context);
  calib::v1::ListActiveCalibrationChangesRequest request;
  request.set_robot(*robot);
  calib::v1::ListActiveCalibrationChangesResponse response;
  absl::Status status = client::ToAbslStatus(
      (*connection)->calib().ListActiveCalibrationChanges(&context, request, &response));
  if (!status.ok()) return status;
  if (ctx.flags.json) {
    PrintJson(response);
    return absl::OkStatus();
  }
  if (response.changes().empty()) {
    std::cout << *robot << ": no active calibration was ever set (the manual tables are in use)\n";
    return absl::OkStatus();
  }
  Table table({"#", "TIME", "FROM", "TO", "BY", "REASON"});
  for (const calib::v1::ActiveCalibrationChange& c : response.changes()) {
    table.AddRow({std::to_string(c.change_id()), FormatTime(c.time()),
                  Short(c.from_calibration()), Short(c.to_calibration()), c.principal(),
                  c.reason()});
  }
  table.Print(std::cout);
  return absl::OkStatus();
}

struct DiffFlags {
  std::string a, b;
  double threshold_sigma = 3;
};

std::string VerdictName(calib::v1::JointComparison::Verdict verdict) {
  switch (verdict) {
    case calib::v1::JointComparison::UNCHANGED:
      return "unchanged";
    case calib::v1::JointComparison::CHANGED:
      return "CHANGED";
    case calib::v1::JointComparison::NOT_COMPARABLE:
      return "not comparable";
    default:
      return "?";
  }
}

absl::Status RunDiff(CommandContext& ctx, const DiffFlags& flags) {
  absl::StatusOr<std::string> a = CalibrationName(flags.a);
  if (!a.ok()) return a.status();
  absl::StatusOr<std::string> b = CalibrationName(flags.b);
  if (!b.ok()) return b.status();
  calib::v1::CompareCalibrationsRequest request;
  request.set_a(*a);
  request.set_b(*b);
  request.set_threshold_sigma(flags.threshold_sigma);
  absl::StatusOr<client::Connection*> connection = ctx.Connect();
  if (!connection.ok()) return connection.status();
  grpc::ClientContext context;
  ctx.Prepare(&context);
  calib::v1::CompareCalibrationsResponse response;
  absl::Status status = client::ToAbslStatus(
      (*connection)->calib().CompareCalibrations(&context, request, &response));
  if (!status.ok()) return status;
  if (ctx.flags.json) {
    PrintJson(response);
    return absl::OkStatus();
  }
  std::cout << "a: " << response.a() << "\nb: " << response.b() << "\n"
            << absl::StrFormat("%d changed, %d unchanged, %d not comparable (changed: |b - a| "
                               "above %g combined sigma somewhere in the shared raw range)\n",
                               response.changed(), response.unchanged(), response.not_comparable(),
                               response.threshold_sigma());
  Table table({"JOINT", "VERDICT", "MAX |b-a| (deg)", "AT RAW", "SIGMA (deg)", "MAX Z",
               "SHARED RAW", "WHY"});
  for (const calib::v1::JointComparison& j : response.joints()) {
    const bool compared = j.verdict() != calib::v1::JointComparison::NOT_COMPARABLE;
    table.AddRow({j.joint(), VerdictName(j.verdict()),
                  compared ? absl::StrFormat("%.3f", j.max_difference_deg()) : "-",
                  compared ? absl::StrFormat("%.0f", j.at_raw()) : "-",
                  compared ? absl::StrFormat("%.3f", j.combined_sigma_deg()) : "-",
                  compared ? absl::StrFormat("%.1f", j.max_z()) : "-",
                  compared ? absl::StrFormat("%.0f..%.0f", j.shared_raw_min(), j.shared_raw_max())
                           : "-",
                  j.reason()});
  }
  table.Print(std::cout);
  return absl::OkStatus();
}

}  // namespace

void AddActiveCalibrationCommands(CLI::App* group, CommandContext& ctx) {
  auto activate = std::make_shared<ActivateFlags>();
  CLI::App* cmd = group->add_subcommand(
      "activate",
      "Make a succeeded calibration the robot's active one (what its driver should load; "
      "ROBOT/manual: none, the manual tables). Every change is recorded: see history.");
  cmd->add_option("CALIBRATION", activate->calibration, "hand-1/cal-1 or hand-1/manual")
      ->required();
  cmd->add_option("--reason", activate->reason, "why, for the record (at most 1000 characters)");
  SetExample(cmd,
             "  calibctl calibration activate hand-1/cal-7 --reason \"after the FFJ3 repair\"\n"
             "  calibctl calibration activate hand-1/manual   # back to the jig tables");
  cmd->callback([&ctx, activate] {
    ctx.action = [&ctx, activate] { return RunActivate(ctx, *activate); };
  });

  auto robot = std::make_shared<std::string>();
  CLI::App* history = group->add_subcommand(
      "history", "The robot's changes of active calibration: when, from, to, by whom, why.");
  history->add_option("ROBOT", *robot, "hand-1 or robots/hand-1")->required();
  SetExample(history, "  calibctl calibration history hand-1");
  history->callback(
      [&ctx, robot] { ctx.action = [&ctx, robot] { return RunHistory(ctx, *robot); }; });

  auto diff = std::make_shared<DiffFlags>();
  CLI::App* diff_cmd = group->add_subcommand(
      "diff",
      "Compare two calibrations joint by joint: the largest curve difference over the raw range "
      "both cover, against their combined 1-sigma (ROBOT/manual: the manual tables; ROBOT: the "
      "active calibration).");
  diff_cmd->add_option("A", diff->a, "hand-1/cal-1, hand-1/manual or hand-1")->required();
  diff_cmd->add_option("B", diff->b, "hand-1/cal-2")->required();
  diff_cmd->add_option("--threshold-sigma", diff->threshold_sigma,
                       "a joint is CHANGED above this many combined sigmas")
      ->check(CLI::Range(0.1, 100.0))
      ->capture_default_str();
  SetExample(diff_cmd,
             "  calibctl calibration diff hand-1 hand-1/cal-8   # the active one against a new one\n"
             "  calibctl calibration diff hand-1/manual hand-1/cal-8");
  diff_cmd->callback([&ctx, diff] { ctx.action = [&ctx, diff] { return RunDiff(ctx, *diff); }; });
}

}  // namespace calib::calibctl
