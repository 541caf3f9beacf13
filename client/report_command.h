// calibctl report: writes the self-contained HTML report of a succeeded
// calibration (client/report/report_html.h): per-joint angle over time,
// calibration curves manual vs new, the fingertip loop test, the markers.
//
// It fetches the calibration, its result with the per-frame angles, the
// robot (for the manual tables) and, unless --no-samples, the plotted
// tracking session's raw sensor samples (ReadSamples), then writes the page.
//
// Example:
//   AddReportCommand(app, ctx);
//   // calibctl report hand-1/cal-1 --out cal-1.html
#ifndef CALIB_CLIENT_REPORT_COMMAND_H_
#define CALIB_CLIENT_REPORT_COMMAND_H_

#include "client/cli_common.h"

namespace calib::calibctl {

void AddReportCommand(CLI::App& app, CommandContext& ctx);

}  // namespace calib::calibctl

#endif  // CALIB_CLIENT_REPORT_COMMAND_H_
