// calibctl calibrate, calibration {list,show,cancel,export} and validate:
// running calibration jobs on calibd and reading their results.
//
// calibration_commands.cc holds the read-side commands; calibration_report.cc
// the report that `calibration show` prints and the summaries of `calibration
// list`; calibrate_command.cc holds `calibrate`, which creates a job, watches
// it and ends with the same report.
//
// Example:
//   AddCalibrationCommands(app, ctx);  // calibration ..., validate
//   AddCalibrateCommand(app, ctx);     // calibrate
#ifndef CALIB_CLIENT_CALIBRATION_COMMANDS_H_
#define CALIB_CLIENT_CALIBRATION_COMMANDS_H_

#include <optional>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "calib/v1/calibration.pb.h"
#include "client/cli_common.h"

namespace calib::calibctl {

void AddCalibrationCommands(CLI::App& app, CommandContext& ctx);
void AddCalibrateCommand(CLI::App& app, CommandContext& ctx);
// calibration activate, calibration history (active_calibration_commands.cc),
// under the `calibration` group.
void AddActiveCalibrationCommands(CLI::App* group, CommandContext& ctx);

// --clock-offset-ms (calibrate, validate): stores the value in
// `*clock_offset_ms`; NaN or beyond the server's +-10 s is a usage error.
void AddClockOffsetOption(CLI::App* command, std::optional<double>* clock_offset_ms,
                          const std::string& help);

// "hand-1/cal-1" or "robots/hand-1/calibrations/cal-1" ->
// "robots/hand-1/calibrations/cal-1"; "hand-1" -> ".../active" (the robot's
// active calibration); INVALID_ARGUMENT otherwise. "hand-1/manual" names the
// robot's manual tables (validate, activate).
absl::StatusOr<std::string> CalibrationName(absl::string_view text);

// A session of `robot_name` ("robots/hand-1"): "s1", "hand-1/s1" or
// "robots/hand-1/sessions/s1".
absl::StatusOr<std::string> SessionOfRobot(const std::string& robot_name, absl::string_view text);

// "SUCCEEDED" -> "succeeded".
std::string StateName(calib::v1::Calibration::State state);

// Prints what `calibration show` prints for `calibration`, fetching its
// result when it SUCCEEDED. With --json: {"calibration": ..., "result": ...}
// (each the protobuf JSON; result null unless SUCCEEDED).
absl::Status PrintCalibrationReport(CommandContext& ctx, client::Connection& connection,
                                    const calib::v1::Calibration& calibration);

// `calibration list`'s RESULT column: "CODE: message" (cut at 60
// characters) when FAILED,
// "12 joints, 1.23 mm RMS, loop 4.00 -> 1.00 mm" when SUCCEEDED, else "-".
std::string ResultColumn(const calib::v1::Calibration& calibration);

// "42%" (rounded down, so a running job never shows 100%).
std::string Percent(double fraction);

// Rows "manual" and `label` (the calibrated tables) of one loop test, each
// first cell prefixed by `indent`; a manual side the server did not compute
// (no frames) is left out.
void AddLoopRows(Table& table, const calib::v1::LoopTestResult& loop, const std::string& indent,
                 const std::string& label);

// The status a finished job ends calibctl with: OK for SUCCEEDED; the job's
// own code and message for FAILED (so the exit status is 10 + that code);
// CANCELLED for CANCELLED.
absl::Status TerminalStatus(const calib::v1::Calibration& calibration);

}  // namespace calib::calibctl

#endif  // CALIB_CLIENT_CALIBRATION_COMMANDS_H_
