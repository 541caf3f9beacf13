// CSV import and export of session samples (calibctl upload / download).
//
// Two formats, both plain comma-separated text without quoting:
//
// Mocap CSV (wide), one row per frame:
//
//   # lines starting with '#' are comments; blank lines are skipped
//   timestamp_s,ff_tip.x,ff_tip.y,ff_tip.z,12.x,12.y,12.z
//   0.000000,12.5,-40.25,310.0,,,
//   0.004167,12.6,-40.20,310.1,1.0,2.0,3.0
//
//   - The first column is `timestamp_s`: seconds on the mocap clock, finite,
//     non-decreasing from row to row.
//   - Then three columns per marker, `<id>.x,<id>.y,<id>.z` in that order. The
//     id is everything before the LAST '.', so ids may contain dots
//     ("hand.ff.3.x" is coordinate x of marker "hand.ff.3"). Ids are unique.
//   - Coordinates are millimetres by default (LengthUnit::kMillimetre) or
//     metres (LengthUnit::kMetre); tables always hold metres.
//   - A marker is not visible in a frame when its three cells are empty or
//     "nan" (any case). Some but not all three missing is an error.
//
// Sensor CSV, one row per sample:
//
//   timestamp_s,FFJ3,FFJ2,THJ4
//   0.000,2048,1733,980
//
//   - `timestamp_s` as above, on the sensor clock.
//   - One column per joint: the raw sensor count (a number; every cell is
//     required). The writer leaves a cell empty only for a joint that some
//     downloaded batches did not carry; such a file does not read back.
//
// Both: cells may have surrounding spaces, lines may end in "\r\n", numbers
// use '.' as decimal point and may have an exponent. Every row has exactly as
// many cells as the header. Errors name file, line and column, e.g.
//   mocap.csv:17: column 'ff_ext.y': not a number: 'abc'
//
// Writers produce the same formats; a written file reads back to identical
// values (floats round-trip exactly).
//
// Example:
//   absl::StatusOr<MocapTable> mocap =
//       ReadMocapCsv("session1/mocap.csv", LengthUnit::kMillimetre);
//   if (!mocap.ok()) return mocap.status();
//   std::cout << mocap->frames() << " frames\n";
#ifndef CALIB_FORMATS_CSV_H_
#define CALIB_FORMATS_CSV_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace calib::formats {

// Length unit of mocap coordinates in a CSV file.
enum class LengthUnit { kMillimetre, kMetre };

// Parses "mm" or "m".
absl::StatusOr<LengthUnit> ParseLengthUnit(absl::string_view text);

// Mocap frames in column layout, the shape of calib.v1.MocapBlock.
struct MocapTable {
  std::vector<std::string> marker_ids;
  // One per frame, seconds on the mocap clock.
  std::vector<double> timestamps_s;
  // Frame-major [frame][marker][x,y,z], metres; 0 where not visible.
  std::vector<float> positions_m;
  // Frame-major [frame][marker]: 1 when visible, 0 when not.
  std::vector<uint8_t> visible;

  int64_t frames() const { return static_cast<int64_t>(timestamps_s.size()); }
  int64_t markers() const { return static_cast<int64_t>(marker_ids.size()); }
};

// Joint sensor samples in column layout, the shape of calib.v1.SensorBlock.
struct SensorTable {
  std::vector<std::string> joints;
  // One per sample, seconds on the sensor clock.
  std::vector<double> timestamps_s;
  // Sample-major [sample][joint] raw counts.
  std::vector<float> raw;

  int64_t samples() const { return static_cast<int64_t>(timestamps_s.size()); }
  int64_t joint_count() const { return static_cast<int64_t>(joints.size()); }
};

// Parses mocap CSV text; `file_name` only appears in error messages.
absl::StatusOr<MocapTable> ParseMocapCsv(absl::string_view text, absl::string_view file_name,
                                         LengthUnit unit);
// Reads and parses a mocap CSV file.
absl::StatusOr<MocapTable> ReadMocapCsv(const std::string& path, LengthUnit unit);

// Parses sensor CSV text; `file_name` only appears in error messages.
absl::StatusOr<SensorTable> ParseSensorCsv(absl::string_view text, absl::string_view file_name);
// Reads and parses a sensor CSV file.
absl::StatusOr<SensorTable> ReadSensorCsv(const std::string& path);

// Formats a table as CSV text (header line, then one line per row).
std::string FormatMocapCsv(const MocapTable& table, LengthUnit unit);
std::string FormatSensorCsv(const SensorTable& table);

// Writes the CSV text to `path` atomically (a temporary file renamed over it).
absl::Status WriteMocapCsv(const MocapTable& table, LengthUnit unit, const std::string& path);
absl::Status WriteSensorCsv(const SensorTable& table, const std::string& path);

// Reads a whole file; the error names the path.
absl::StatusOr<std::string> ReadFileToString(const std::string& path);
// Writes `contents` to `path` via a temporary file in the same directory.
absl::Status WriteFileAtomically(const std::string& path, absl::string_view contents);

}  // namespace calib::formats

#endif  // CALIB_FORMATS_CSV_H_
