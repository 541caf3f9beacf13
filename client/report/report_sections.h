// Internal to the report (report_html.h): the sections after the per-joint
// cards (the loop test, the markers, the warnings and details) and the small
// formatting helpers every section shares. Not an API: the page is.
#ifndef CALIB_CLIENT_REPORT_REPORT_SECTIONS_H_
#define CALIB_CLIENT_REPORT_REPORT_SECTIONS_H_

#include <string>

#include "absl/strings/string_view.h"
#include "calib/v1/calibration.pb.h"
#include "calib/v1/robot.pb.h"

namespace calib::report::internal {

inline constexpr char kManualColor[] = "#e07b00";
inline constexpr char kNewColor[] = "#1565c0";
// Chart height (px at 1:1; the page scales charts to its grid cells).
inline constexpr int kChartH = 250;

// XML-escaped text.
std::string E(absl::string_view text);
// Metres as millimetres, 2 decimals.
std::string Mm(double metres);
// "robots/hand/sessions/loop-th-ff" -> "loop-th-ff".
std::string LastSegment(absl::string_view name);
// The id attribute of a joint's card: "joint-" and letters, digits, '-', '_'.
std::string Anchor(absl::string_view joint);
// A table cell, right-aligned unless `left`.
void AppendCell(std::string& out, absl::string_view text, bool left = false);
// The result's warnings and its joints': what the header counts and the
// Warnings section lists.
int WarningCount(const calib::v1::CalibrationResult& r);

// The fingertip loop test: bars of mean and p95 per pair, the table, and per
// pair the contact error over time, manual vs new.
void AppendLoopTest(std::string& out, const calib::v1::CalibrationResult& r);
// Marker residuals and site shifts.
void AppendMarkers(std::string& out, const calib::v1::CalibrationResult& r,
                   const calib::v1::Robot& robot);
// Every warning (the result's, then each joint's, named and linked), stage
// times, the mocap -> model transform.
void AppendDetails(std::string& out, const calib::v1::CalibrationResult& r);

}  // namespace calib::report::internal

#endif  // CALIB_CLIENT_REPORT_REPORT_SECTIONS_H_
