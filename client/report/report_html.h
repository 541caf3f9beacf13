// The calibration report: one self-contained HTML page per calibration
// (`calibctl report`), with the paper's figures for it.
//
// The page holds only inline CSS and inline SVG charts (svg_plot.h): no
// scripts, fonts, images or style sheets are fetched, and a
// Content-Security-Policy of default-src 'none' tells the browser to refuse
// any fetch. The whole page is well-formed XML, so it can be checked with an
// XML parser. It is laid out for a laptop screen (~1366 px wide and up) and
// stacks the charts in one column on narrower ones.
//
// Sections, in order:
//   - header: robot, calibration, state, times, sessions, clock offset,
//     marker residual, counts, the tally of verdicts, loop-test summary;
//   - per-joint summary table (kind, status, the new curve's 1-sigma band,
//     the manual table's difference from it in sigma, the verdict, samples,
//     coverage, max change vs manual, warnings), each row linking to its
//     joint, and how to read the verdicts (joint_accuracy.h: thresholds);
//   - per joint: the verdict; the angle over time (marker estimate vs manual
//     vs new, on the mocap clock), the curve raw -> angle (manual vs new ±
//     1-sigma, the fit's data points, the covered raw range shaded), and the
//     difference from the manual table (new - manual ± 1-sigma, data -
//     manual); the marker-estimate scatter (residual_rms_deg) explained as
//     the per-frame estimates' noise, not the curve's error; a joint that
//     kept its manual calibration says why;
//   - the fingertip loop test per session and finger pair (mean and p95,
//     manual vs new, mm) and per pair its contact error over time, manual
//     vs new (LoopTestResult.time_s and the two error series);
//   - markers: residual RMS and site shift (identified - measured) per
//     marker, mm, and the positions in their body frames;
//   - warnings (every one the header counts: the result's and each
//     joint's), stage times, the mocap -> model transform.
//
// Example:
//   ReportInput input;
//   input.calibration = calibration;  // GetCalibration
//   input.result = result;            // GetCalibrationResult, include_angles
//   input.robot = robot;              // GetRobot
//   input.sensors = collector.TakeSensors();  // ReadSamples of the session
//   input.plotted_session = result.angles(0).session();
//   absl::StatusOr<std::string> html = BuildReportHtml(input);
#ifndef CALIB_CLIENT_REPORT_REPORT_HTML_H_
#define CALIB_CLIENT_REPORT_REPORT_HTML_H_

#include <string>

#include "absl/status/statusor.h"
#include "calib/v1/calibration.pb.h"
#include "calib/v1/robot.pb.h"
#include "formats/csv.h"

namespace calib::report {

struct ReportInput {
  // A SUCCEEDED calibration and its result (with the per-frame angles for
  // the time plots; without them those plots show the sensor lines only).
  calib::v1::Calibration calibration;
  calib::v1::CalibrationResult result;
  // The calibrated robot: its config's manual tables are the baseline.
  calib::v1::Robot robot;
  // The tracking session plotted over time: a session of result.angles;
  // empty = the first one there.
  std::string plotted_session;
  // That session's raw sensor samples (sensor clock). Empty: the manual and
  // new lines over time are left out, and `sensors_note` says why.
  formats::SensorTable sensors;
  std::string sensors_note;
  // Footer text, e.g. "calibctl 0.1.0, 2024-05-01T12:00:00Z".
  std::string generator;
};

// The page. FAILED_PRECONDITION unless the calibration SUCCEEDED;
// INVALID_ARGUMENT when the result belongs to another calibration,
// `plotted_session` is not among the result's angles, or the angles' or the
// samples' sizes disagree. Problems confined to one joint (an invalid manual
// table, an unreadable curve, curve parameters that disagree with the
// curve_points) are shown on its card instead.
absl::StatusOr<std::string> BuildReportHtml(const ReportInput& input);

}  // namespace calib::report

#endif  // CALIB_CLIENT_REPORT_REPORT_HTML_H_
