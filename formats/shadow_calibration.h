// Importing manual (jig) calibrations from Shadow's `calibration.yaml`
// (docs/formats.md §2) into a robot config, for
// `calibctl robot create ... --manual-calibration calibration.yaml`.
//
// Purpose: labs keep their jig calibrations in the file Shadow's driver reads.
// Real files carry defects the server refuses (robot_validation.cc: a manual
// table needs >= 2 points, distinct raw values and an angle strictly
// monotonic in raw), so the import finds and names every one, and can repair
// the repairable ones by dropping the fewest points.
//
// The file. Both forms Shadow's tools have written are read:
//   sr_calibrations: [                                   # YAML flow lists
//   ["FFJ1", [[3001.0, 0.0], [2319.0, 22.5], [1484.0, 45.0]]],
//   ]
//   sr_calibrations_coupled: [
//   [["THJ4", "THJ5"], [[[1591.0, 365.0], 0.0, -60.0], ...]],
//   ]
// and the older Python-dict form `{'sr_calibrations': [...]}`; comments,
// trailing commas, single or double quotes and block lists are all YAML.
// Rows are [raw count, angle in degrees] in any order (the driver sorts by
// raw). Numbers must be plain YAML numbers; a quoted "1200" is an error.
//
// Hard errors (INVALID_ARGUMENT "file:line:col: problem", or "file:line:"
// for a joint listed twice): YAML syntax, a malformed entry, a joint name
// that is not a string, a row that is not a pair of numbers, a NaN or
// infinite value, a joint listed twice in a section, a file with neither key
// or no joint at all. NOT_FOUND when the file is missing.
//
// Defects (ShadowTableDefect, message "file:line: JOINT: problem", the line
// of the joint's entry): a table the server would refuse, e.g.
//   calibration.yaml:3: FFJ2: not monotonic: raw 1162 -> 0 deg,
//   2164 -> 45 deg, 2612.7 -> 22.5 deg (in raw order; the angle rises then
//   falls)
// Flat tables (every row at one angle, e.g. [[0.0, 20.0], [1.0, 20.0]]) are
// what Shadow's tools write for a joint they did not calibrate: a defect that
// no repair fixes (it would leave one point); skip such joints instead.
//
// Coupled entries. Shadow's driver interpolates a coupled pair in 2-D:
// both joints' angles from both raw values (Delaunay triangulation in
// sr_robot_lib), and it prefers a coupled entry over a joint's own table.
// calib models one sensor per joint with a 1-D table
// (calib.v1.JointSensor.manual_calibration), so a coupled entry is split into
// two tables (raw1 -> angle1, raw2 -> angle2) when that loses nothing that
// matters: rows at one jig angle are merged into one row at their mean raw,
// which must leave each joint's angle a strictly monotonic function of its
// own raw value, with the spread of raw at one angle worth at most
// kCoupledCrossTalkToleranceDeg at the local slope (the other joint's
// cross-talk). Each joint is judged on its own: one that fails is truly 2-D,
// a kTwoDimensional defect (not repairable), while its partner may still
// split. A split is reported as a warning; a joint in both sections takes
// the coupled calibration, as in the driver (warning).
// Real files seen (shadow-robot/sr-config) have no coupled section; Shadow's
// own test data has a 3-row placeholder written without the list around each
// entry (refused as malformed: the driver cannot read it either), which,
// written properly, comes out as 2-D.
//
// Repairs (RepairShadowTable): the longest subsequence of rows, in raw
// order, with raw and angle both strictly monotonic; among equally long
// ones, the one keeping most of the table's extreme-angle rows (the jig's
// end positions); remaining ties keep the lower raw. A table left with < 2
// points stays an error.
//
// Example:
//   absl::StatusOr<ShadowCalibrationFile> file = LoadShadowCalibration("calibration.yaml");
//   if (!file.ok()) return file.status();
//   ShadowImportOptions options;
//   options.repair_tables = true;
//   absl::StatusOr<ShadowImportSummary> summary = ImportShadowCalibration(*file, options, config);
//   if (!summary.ok()) return summary.status();  // lists every problem
//   for (const ShadowRepair& r : summary->repairs) std::cout << FormatRepair(r) << "\n";
#ifndef CALIB_FORMATS_SHADOW_CALIBRATION_H_
#define CALIB_FORMATS_SHADOW_CALIBRATION_H_

#include <array>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "calib/v1/robot.pb.h"

namespace calib::formats {

// A coupled entry splits into 1-D tables only when using one mean raw per jig
// angle moves no row by more than this (degrees, at the table's local slope).
inline constexpr double kCoupledCrossTalkToleranceDeg = 0.5;
// The raw range the server accepts (robot_validation.cc).
inline constexpr double kShadowMaxRaw = 65535;

// One [raw, angle] row as read. `line` is 1-based.
struct ShadowPoint {
  double raw = 0;
  double angle_deg = 0;
  int line = 0;
};

// One joint's 1-D table.
struct ShadowJointTable {
  std::string joint;
  int line = 0;                     // the entry's line (1-based)
  std::vector<ShadowPoint> points;  // file order
  // Set when the table was split from an sr_calibrations_coupled entry: the
  // other joint of the pair.
  std::string coupled_with;
};

// One row of a coupled entry: [[raw1, raw2], angle1, angle2].
struct ShadowCoupledPoint {
  std::array<double, 2> raw = {0, 0};
  std::array<double, 2> angle_deg = {0, 0};
  int line = 0;
};

struct ShadowCoupledEntry {
  std::array<std::string, 2> joints;
  int line = 0;
  std::vector<ShadowCoupledPoint> points;  // file order
};

enum class ShadowDefect {
  kTooFewPoints,          // fewer than 2 rows
  kFlat,                  // every row at one angle (an uncalibrated placeholder)
  kRawOutOfRange,         // raw outside 0..kShadowMaxRaw
  kDuplicatePoint,        // the same [raw, angle] more than once
  kDuplicateRaw,          // one raw value with different angles
  kNotStrictlyMonotonic,  // the angle stays equal between neighbouring raws
  kNotMonotonic,          // the angle turns (rises then falls) along raw
  kTwoDimensional,        // a coupled entry that cannot split (see above)
};

// True for the kinds RepairShadowTable fixes by dropping rows (when at least
// 2 rows remain).
bool IsRepairable(ShadowDefect kind);

struct ShadowTableDefect {
  std::string joint;
  int line = 0;
  ShadowDefect kind = ShadowDefect::kNotMonotonic;
  std::string message;  // "file:line: JOINT: problem, the rows involved"
};

struct ShadowWarning {
  std::string joint;  // empty for file-level warnings
  int line = 0;
  std::string message;  // "file:line: JOINT: ..."
};

struct ShadowCalibrationFile {
  std::string file_name;
  std::vector<ShadowJointTable> joints;     // sr_calibrations, file order
  std::vector<ShadowCoupledEntry> coupled;  // sr_calibrations_coupled, file order
  // The 1-D table of each joint as the import uses it: the sr_calibrations
  // tables, with a coupled joint's split table in place of (or after) its
  // own; joints of 2-D coupled entries are absent (their defect says why).
  std::vector<ShadowJointTable> tables;
  std::vector<ShadowTableDefect> defects;  // by line
  std::vector<ShadowWarning> warnings;     // by line
};

// Parses the file's text; `file_name` labels messages.
absl::StatusOr<ShadowCalibrationFile> ParseShadowCalibration(absl::string_view text,
                                                             absl::string_view file_name);
// Reads and parses `path` (messages name the path).
absl::StatusOr<ShadowCalibrationFile> LoadShadowCalibration(const std::string& path);

// The defects of one table (what the parser reports for each of `tables`).
std::vector<ShadowTableDefect> FindTableDefects(const ShadowJointTable& table,
                                                absl::string_view file_name);

// What a repair keeps and drops, each in file order.
struct ShadowRepair {
  std::string joint;
  int line = 0;
  std::vector<ShadowPoint> kept;
  std::vector<ShadowPoint> dropped;
};

// The repair described above. Deterministic; kept.size() may be < 2.
ShadowRepair RepairShadowTable(const ShadowJointTable& table);

// "FFJ2 (line 3): dropped 1 of 5 points: raw 1162 -> 0 deg; kept 4".
std::string FormatRepair(const ShadowRepair& repair);

struct ShadowImportOptions {
  // Repair the repairable defects instead of refusing the file.
  bool repair_tables = false;
  // File joints (names as in the file) to leave out: the robot keeps its
  // existing table for them. Each must be in the file.
  std::vector<std::string> skip_joints;
  // Prepended to every file joint name before matching the robot's sensors
  // (e.g. "rh_" for a ROS-named model).
  std::string joint_prefix;
};

struct ShadowImportSummary {
  std::vector<std::string> imported;       // sensors whose table came from the file
  std::vector<std::string> kept_existing;  // sensors that kept their table
  std::vector<std::string> skipped;        // file joints left out on request
  std::vector<ShadowRepair> repairs;       // joint names with the prefix
  std::vector<std::string> warnings;       // the file's warning messages
};

// Replaces the manual table of every config sensor the file calibrates.
// Joints in the file that the config has no sensor for are errors (a
// misspelt or differently prefixed name would otherwise be dropped
// silently); name them in skip_joints to leave them out. Sensors the file
// does not mention keep their table. On error `config` is unchanged and the
// INVALID_ARGUMENT message lists every problem, one per line: unrepaired or
// unrepairable defects, repairs that leave < 2 points, unknown joints, skip
// names the file does not have.
absl::StatusOr<ShadowImportSummary> ImportShadowCalibration(const ShadowCalibrationFile& file,
                                                            const ShadowImportOptions& options,
                                                            calib::v1::RobotConfig& config);

}  // namespace calib::formats

#endif  // CALIB_FORMATS_SHADOW_CALIBRATION_H_
