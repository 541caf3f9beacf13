#include "formats/c3d_mocap.h"

#include <optional>
#include <utility>

#include "absl/container/flat_hash_map.h"
#include "absl/status/status.h"
#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "calib/check.h"

namespace calib::formats {
namespace {

// At most this many of the file's points are listed in an error.
constexpr int64_t kListedPoints = 40;

// The point a label names, or why there is none.
struct Lookup {
  std::optional<int64_t> point;
  bool ignoring_case = false;
  std::string problem;  // when !point: why
};

// Points by trimmed label, exact and lower-cased.
class LabelIndex {
 public:
  explicit LabelIndex(const io::C3dFile& file) : file_(file) {
    for (int64_t p = 0; p < file.points(); ++p) {
      const std::string label(absl::StripAsciiWhitespace(file.labels[p]));
      if (label.empty()) continue;
      exact_[label].push_back(p);
      folded_[absl::AsciiStrToLower(label)].push_back(p);
    }
  }

  absl::StatusOr<Lookup> Find(absl::string_view marker_id, absl::string_view raw_label,
                              absl::string_view file_name) const {
    const std::string label(absl::StripAsciiWhitespace(raw_label));
    Lookup lookup;
    if (!file_.labels_from_file) {
      lookup.problem = "the file has no point labels";
      return lookup;
    }
    if (auto it = exact_.find(label); it != exact_.end()) {
      if (it->second.size() > 1) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "%s: marker '%s': label '%s' is ambiguous: points %d and %d both have it", file_name,
            marker_id, label, it->second[0] + 1, it->second[1] + 1));
      }
      lookup.point = it->second[0];
      return lookup;
    }
    if (auto it = folded_.find(absl::AsciiStrToLower(label)); it != folded_.end()) {
      if (it->second.size() == 1) {
        lookup.point = it->second[0];
        lookup.ignoring_case = true;
        return lookup;
      }
      lookup.problem =
          absl::StrFormat("no exact match and %d points match ignoring case", it->second.size());
      return lookup;
    }
    lookup.problem = "no point has this label";
    return lookup;
  }

 private:
  const io::C3dFile& file_;
  absl::flat_hash_map<std::string, std::vector<int64_t>> exact_;
  absl::flat_hash_map<std::string, std::vector<int64_t>> folded_;
};

// "1 RFT1, 2 RFT2, ..." (the first kListedPoints).
std::string ListPoints(const io::C3dFile& file) {
  std::vector<std::string> listed;
  for (int64_t p = 0; p < std::min(file.points(), kListedPoints); ++p) {
    listed.push_back(file.labels[p].empty() ? absl::StrCat(p + 1)
                                            : absl::StrCat(p + 1, " ", file.labels[p]));
  }
  std::string text = absl::StrJoin(listed, ", ");
  if (file.points() > kListedPoints) {
    absl::StrAppend(&text, ", ... (", file.points() - kListedPoints, " more)");
  }
  return text;
}

}  // namespace

std::vector<C3dMarkerSource> MarkerSources(const calib::v1::RobotConfig& config) {
  std::vector<C3dMarkerSource> sources;
  for (const calib::v1::Marker& marker : config.markers()) {
    sources.push_back({marker.id(), marker.mocap_label(), marker.mocap_index()});
  }
  return sources;
}

absl::string_view C3dMatchByName(C3dMarkerMatch::By by) {
  switch (by) {
    case C3dMarkerMatch::By::kLabel:
      return "mocap_label";
    case C3dMarkerMatch::By::kIndex:
      return "mocap_index";
    case C3dMarkerMatch::By::kId:
      return "id";
  }
  return "?";
}

absl::StatusOr<C3dMocap> MapC3dToMarkers(const io::C3dFile& file,
                                         const std::vector<C3dMarkerSource>& markers,
                                         absl::string_view file_name,
                                         const C3dMappingOptions& options) {
  CALIB_CHECK(file.valid.size() == static_cast<size_t>(file.frames * file.points()) &&
              file.positions_m.size() == file.valid.size() * 3)
      << "C3dFile arrays do not match frames x points";
  if (markers.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(
        file_name, ": the robot config lists no markers: nothing to map the C3D points to"));
  }
  const LabelIndex index(file);
  C3dMocap mocap;
  std::vector<std::string> missing;
  // Which marker took each point, to refuse a point serving two markers.
  absl::flat_hash_map<int64_t, std::string> taken;
  for (const C3dMarkerSource& marker : markers) {
    C3dMarkerMatch match;
    match.marker_id = marker.id;
    std::optional<int64_t> point;
    std::string problem;
    if (marker.mocap_index < 0) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "robot config: marker '%s': mocap_index %d (1-based point number; 0 = not set)",
          marker.id, marker.mocap_index));
    }
    const bool by_label = !absl::StripAsciiWhitespace(marker.mocap_label).empty();
    if (by_label || marker.mocap_index == 0) {
      match.by = by_label ? C3dMarkerMatch::By::kLabel : C3dMarkerMatch::By::kId;
      const std::string& label = by_label ? marker.mocap_label : marker.id;
      absl::StatusOr<Lookup> lookup = index.Find(marker.id, label, file_name);
      if (!lookup.ok()) return lookup.status();
      point = lookup->point;
      match.ignoring_case = lookup->ignoring_case;
      problem = absl::StrCat(by_label ? "mocap_label '" : "id '", absl::StripAsciiWhitespace(label),
                             "': ", lookup->problem);
    } else {
      match.by = C3dMarkerMatch::By::kIndex;
      if (marker.mocap_index <= file.points()) {
        point = marker.mocap_index - 1;
      } else {
        problem = absl::StrFormat("mocap_index %d: the file has %d points", marker.mocap_index,
                                  file.points());
      }
    }
    if (!point) {
      missing.push_back(absl::StrCat(marker.id, " (", problem, ")"));
      continue;
    }
    match.point = *point;
    match.label = file.labels[*point];
    if (auto [it, inserted] = taken.try_emplace(*point, marker.id); !inserted) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "%s: markers '%s' and '%s' both map to point %d%s", file_name, it->second, marker.id,
          *point + 1, match.label.empty() ? "" : absl::StrCat(" '", match.label, "'")));
    }
    mocap.matches.push_back(std::move(match));
  }
  if (!missing.empty() && !options.allow_missing_markers) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s: no point for %d of the robot's %d markers: %s; the file's points: %s", file_name,
        missing.size(), markers.size(), absl::StrJoin(missing, ", "), ListPoints(file)));
  }
  if (mocap.matches.empty()) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s: none of the robot's %d markers has a point in the file: %s; the file's points: %s",
        file_name, markers.size(), absl::StrJoin(missing, ", "), ListPoints(file)));
  }
  mocap.missing = std::move(missing);
  mocap.unmapped_points = file.points() - static_cast<int64_t>(mocap.matches.size());

  MocapTable& table = mocap.table;
  const int64_t columns = static_cast<int64_t>(mocap.matches.size());
  for (const C3dMarkerMatch& match : mocap.matches) table.marker_ids.push_back(match.marker_id);
  table.timestamps_s.reserve(file.frames);
  table.positions_m.reserve(file.frames * columns * 3);
  table.visible.reserve(file.frames * columns);
  for (int64_t f = 0; f < file.frames; ++f) {
    table.timestamps_s.push_back(static_cast<double>(file.first_frame - 1 + f) / file.rate_hz);
    for (const C3dMarkerMatch& match : mocap.matches) {
      const bool visible = file.Valid(f, match.point);
      const float* xyz = file.Position(f, match.point);
      for (int i = 0; i < 3; ++i) table.positions_m.push_back(visible ? xyz[i] : 0.0f);
      table.visible.push_back(visible ? 1 : 0);
    }
  }
  return mocap;
}

}  // namespace calib::formats
