// C3D points -> the robot's markers: the mocap table `calibctl upload
// --mocap file.c3d` sends (the same MocapTable the CSV reader makes).
//
// Which point is which marker, for each marker of the robot config
// (calib.v1.Marker), in config order:
//   1. `mocap_label` set: the point with that label (POINT:LABELS);
//   2. else `mocap_index` > 0: point number `mocap_index` (1-based, as C3D
//      numbers its points);
//   3. else the point labelled with the marker's `id`.
// Labels compare after trimming blanks: an exact match if there is one (two
// points with the same exact label are an error), else a case-insensitive
// match if exactly one point has it. One point serves one marker at most.
//
// Markers without a point are an INVALID_ARGUMENT error that lists every one
// of them with the reason and the file's points, unless
// `allow_missing_markers`: then they are left out of the table (the session
// never sees them; the calibration reports markers it never saw) and listed
// in `missing`. Points that no marker maps to are ignored and counted.
//
// The table: `marker_ids` are the mapped markers' ids in config order; frame
// i is at (first_frame - 1 + i) / rate_hz seconds; positions in metres; a
// point that is invalid in a frame (C3D residual word < 0) is not visible.
//
// Example:
//   absl::StatusOr<io::C3dFile> c3d = io::ReadC3dFile("walk.c3d");
//   if (!c3d.ok()) return c3d.status();
//   absl::StatusOr<C3dMocap> mocap =
//       MapC3dToMarkers(*c3d, MarkerSources(robot.config()), "walk.c3d");
//   if (!mocap.ok()) return mocap.status();
//   SampleBatcher batcher(&mocap->table, nullptr);
#ifndef CALIB_FORMATS_C3D_MOCAP_H_
#define CALIB_FORMATS_C3D_MOCAP_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "calib/io/c3d.h"
#include "calib/v1/robot.pb.h"
#include "formats/csv.h"

namespace calib::formats {

// What the mapping needs of a calib.v1.Marker.
struct C3dMarkerSource {
  std::string id;
  std::string mocap_label;
  int mocap_index = 0;  // 1-based; 0 = not set
};

// The config's markers, in order.
std::vector<C3dMarkerSource> MarkerSources(const calib::v1::RobotConfig& config);

// How one marker found its point.
struct C3dMarkerMatch {
  enum class By { kLabel, kIndex, kId };
  std::string marker_id;
  int64_t point = 0;  // 0-based
  std::string label;  // the point's label ("" when the file has none)
  By by = By::kLabel;
  bool ignoring_case = false;
};

// "mocap_label", "mocap_index" or "id".
absl::string_view C3dMatchByName(C3dMarkerMatch::By by);

struct C3dMocap {
  MocapTable table;
  // One per mapped marker, in config order (as table.marker_ids).
  std::vector<C3dMarkerMatch> matches;
  // Markers left out (allow_missing_markers), each "id (reason)".
  std::vector<std::string> missing;
  // C3D points no marker maps to.
  int64_t unmapped_points = 0;
};

struct C3dMappingOptions {
  bool allow_missing_markers = false;
};

// Maps `file`'s points to `markers` by the rule above; `file_name` only
// appears in messages.
absl::StatusOr<C3dMocap> MapC3dToMarkers(const io::C3dFile& file,
                                         const std::vector<C3dMarkerSource>& markers,
                                         absl::string_view file_name,
                                         const C3dMappingOptions& options = {});

}  // namespace calib::formats

#endif  // CALIB_FORMATS_C3D_MOCAP_H_
