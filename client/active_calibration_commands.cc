// calibctl calibration activate|history|diff|drift: which calibration a
// robot's driver should load (SetActiveCalibration), the record of every
// change, how two calibrations differ joint by joint (CompareCalibrations),
// and each joint across the robot's calibrations over time.
#include <CLI/CLI.hpp>
#include <algorithm>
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

absl::StatusOr<calib::v1::CompareCalibrationsResponse> Compare(CommandContext& ctx,
                                                               client::Connection& connection,
                                                               const std::string& a,
                                                               const std::string& b) {
  calib::v1::CompareCalibrationsRequest request;
  request.set_a(a);
  request.set_b(b);
  grpc::ClientContext context;
  ctx.Prepare(&context);
  calib::v1::CompareCalibrationsResponse response;
  absl::Status status =
      client::ToAbslStatus(connection.calib().CompareCalibrations(&context, request, &response));
  if (!status.ok()) return status;
  return response;
}

// "0.12 (0.8)": max |difference| in degrees and in combined sigmas; "-" when
// not comparable.
std::string DriftCell(const calib::v1::JointComparison& j) {
  if (j.verdict() == calib::v1::JointComparison::NOT_COMPARABLE) return "-";
  return absl::StrFormat("%.2f (%.1f)%s", j.max_difference_deg(), j.max_z(),
                         j.verdict() == calib::v1::JointComparison::CHANGED ? " *" : "");
}

// Each joint across the robot's succeeded calibrations, oldest first: the
// change from the previous one, and from the oldest.
absl::Status RunDrift(CommandContext& ctx, const std::string& robot_arg) {
  absl::StatusOr<std::string> robot = client::RobotName(robot_arg);
  if (!robot.ok()) return robot.status();
  absl::StatusOr<client::Connection*> connection = ctx.Connect();
  if (!connection.ok()) return connection.status();
  std::vector<calib::v1::Calibration> history;
  calib::v1::ListCalibrationsRequest list;
  list.set_parent(*robot);
  list.set_page_size(1000);
  list.set_state(calib::v1::Calibration::SUCCEEDED);
  do {
    grpc::ClientContext context;
    ctx.Prepare(&context);
    calib::v1::ListCalibrationsResponse page;
    absl::Status status =
        client::ToAbslStatus((*connection)->calib().ListCalibrations(&context, list, &page));
    if (!status.ok()) return status;
    history.insert(history.end(), page.calibrations().begin(), page.calibrations().end());
    list.set_page_token(page.next_page_token());
  } while (!list.page_token().empty());
  std::sort(history.begin(), history.end(), [](const auto& x, const auto& y) {
    return std::make_pair(x.finish_time().seconds(), x.finish_time().nanos()) <
           std::make_pair(y.finish_time().seconds(), y.finish_time().nanos());
  });
  if (history.size() < 2) {
    std::cout << *robot << ": " << history.size()
              << " succeeded calibration(s); drift needs at least two\n";
    return absl::OkStatus();
  }
  // steps[i]: calibration i against i-1; overall: the newest against the oldest.
  std::vector<calib::v1::CompareCalibrationsResponse> steps;
  for (size_t i = 1; i < history.size(); ++i) {
    absl::StatusOr<calib::v1::CompareCalibrationsResponse> step =
        Compare(ctx, **connection, history[i - 1].name(), history[i].name());
    if (!step.ok()) return step.status();
    steps.push_back(*std::move(step));
  }
  absl::StatusOr<calib::v1::CompareCalibrationsResponse> overall =
      Compare(ctx, **connection, history.front().name(), history.back().name());
  if (!overall.ok()) return overall.status();
  if (ctx.flags.json) {
    for (const auto& step : steps) PrintJson(step);
    PrintJson(*overall);
    return absl::OkStatus();
  }
  std::cout << *robot << ": " << history.size()
            << " succeeded calibrations, oldest first; each cell is the largest change of the "
               "joint's curve from the previous calibration, deg (in combined sigmas; * above 3)\n";
  std::vector<std::string> header = {"JOINT"};
  for (size_t i = 1; i < history.size(); ++i) {
    header.push_back(absl::StrCat(Short(history[i].name()), " ",
                                  FormatTime(history[i].finish_time()).substr(0, 10)));
  }
  header.push_back(absl::StrCat("OLDEST->NEWEST"));
  Table table(header);
  for (int k = 0; k < overall->joints_size(); ++k) {
    std::vector<std::string> row = {overall->joints(k).joint()};
    for (const auto& step : steps) {
      std::string cell = "-";
      for (const calib::v1::JointComparison& j : step.joints()) {
        if (j.joint() == overall->joints(k).joint()) cell = DriftCell(j);
      }
      row.push_back(cell);
    }
    row.push_back(DriftCell(overall->joints(k)));
    table.AddRow(row);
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

  auto drift_robot = std::make_shared<std::string>();
  CLI::App* drift = group->add_subcommand(
      "drift",
      "Each joint across the robot's succeeded calibrations, oldest first: how far its curve "
      "moved from one calibration to the next and overall, in degrees and combined sigmas.");
  drift->add_option("ROBOT", *drift_robot, "hand-1 or robots/hand-1")->required();
  SetExample(drift, "  calibctl calibration drift hand-1");
  drift->callback([&ctx, drift_robot] {
    ctx.action = [&ctx, drift_robot] { return RunDrift(ctx, *drift_robot); };
  });
}

}  // namespace calib::calibctl
