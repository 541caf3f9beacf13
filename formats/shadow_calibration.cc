#include "formats/shadow_calibration.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <map>
#include <optional>
#include <set>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "calib/check.h"
#include "formats/csv.h"
#include "formats/shadow_calibration_internal.h"

namespace calib::formats::internal {

// The shortest decimal that reads back as `v` ("2400.82", "1162", "0.5").
std::string Num(double v) {
  char buffer[64];
  auto result = std::to_chars(buffer, buffer + sizeof(buffer), v);
  return std::string(buffer, result.ptr);
}

std::string Row(const ShadowPoint& p) {
  return absl::StrCat(Num(p.raw), " -> ", Num(p.angle_deg), " deg");
}

// "raw 1162 -> 0 deg, 2164 -> 45 deg": every row, or only the `shown` ones
// with "..." for each run left out.
std::string Rows(const std::vector<ShadowPoint>& points, const std::vector<bool>& shown) {
  std::vector<std::string> parts;
  bool gap = false;
  for (size_t i = 0; i < points.size(); ++i) {
    if (!shown.empty() && !shown[i]) {
      gap = true;
      continue;
    }
    if (gap) parts.push_back("...");
    gap = false;
    parts.push_back(Row(points[i]));
  }
  if (gap) parts.push_back("...");
  return absl::StrCat("raw ", absl::StrJoin(parts, ", "));
}

std::string DefectPrefix(absl::string_view file, int line, const std::string& joint) {
  return absl::StrCat(file, ":", line, ": ", joint, ": ");
}

}  // namespace calib::formats::internal

namespace calib::formats {
namespace {

using internal::DefectPrefix;
using internal::kMinPoints;
using internal::Num;
using internal::Rows;

constexpr char kKeyTables[] = "sr_calibrations";
constexpr char kKeyCoupled[] = "sr_calibrations_coupled";

// "file:line:col: " for a YAML node (yaml-cpp marks are 0-based).
std::string Where(absl::string_view file, const YAML::Mark& mark) {
  if (mark.is_null()) return absl::StrCat(file, ": ");
  return absl::StrCat(file, ":", mark.line + 1, ":", mark.column + 1, ": ");
}

int LineOf(const YAML::Node& node) { return node.Mark().is_null() ? 0 : node.Mark().line + 1; }

absl::Status ErrorAt(absl::string_view file, const YAML::Node& node, absl::string_view problem) {
  return absl::InvalidArgumentError(absl::StrCat(Where(file, node.Mark()), problem));
}

std::string Describe(const YAML::Node& node) {
  switch (node.Type()) {
    case YAML::NodeType::Scalar:
      return absl::StrCat("'", node.Scalar(), "'");
    case YAML::NodeType::Sequence:
      return absl::StrCat("a list of ", node.size());
    case YAML::NodeType::Map:
      return "a mapping";
    default:
      return "nothing";
  }
}

// A plain YAML number; quoted scalars are strings (the driver refuses them).
absl::StatusOr<double> ParseNumber(absl::string_view file, const YAML::Node& node,
                                   const std::string& what) {
  if (!node.IsScalar()) {
    return ErrorAt(file, node, absl::StrCat(what, ": expected a number, found ", Describe(node)));
  }
  const std::string& text = node.Scalar();
  if (node.Tag() != "?") {
    return ErrorAt(file, node,
                   absl::StrCat(what, ": \"", text, "\" is quoted, so a string, not a number"));
  }
  static const std::set<std::string>* const kSpecials =
      new std::set<std::string>{".nan",  ".NaN",  ".NAN",  ".inf",  ".Inf",  ".INF",
                                "+.inf", "+.Inf", "+.INF", "-.inf", "-.Inf", "-.INF"};
  if (kSpecials->count(text) > 0) {
    return ErrorAt(file, node, absl::StrCat(what, ": ", text, " is not finite"));
  }
  absl::string_view digits = text;
  if (!digits.empty() && digits.front() == '+') digits.remove_prefix(1);
  double value = 0;
  auto result = std::from_chars(digits.data(), digits.data() + digits.size(), value);
  if (digits.empty() || result.ec != std::errc() || result.ptr != digits.data() + digits.size()) {
    return ErrorAt(file, node, absl::StrCat(what, ": '", text, "' is not a number"));
  }
  if (!std::isfinite(value)) {
    return ErrorAt(file, node, absl::StrCat(what, ": ", text, " is not finite"));
  }
  return value;
}

absl::StatusOr<std::string> ParseJointName(absl::string_view file, const YAML::Node& node,
                                           const std::string& what) {
  if (!node.IsScalar() || node.Scalar().empty()) {
    return ErrorAt(file, node,
                   absl::StrCat(what, ": expected a joint name, found ", Describe(node)));
  }
  return node.Scalar();
}

// ["FFJ1", [[raw, angle_deg], ...]]
absl::StatusOr<ShadowJointTable> ParseTable(absl::string_view file, const YAML::Node& entry,
                                            int index) {
  const std::string label = absl::StrCat(kKeyTables, "[", index, "]");
  if (!entry.IsSequence() || entry.size() != 2) {
    return ErrorAt(file, entry,
                   absl::StrCat(label, ": expected [JOINT, [[raw, angle_deg], ...]], found ",
                                Describe(entry)));
  }
  ShadowJointTable table;
  table.line = LineOf(entry);
  absl::StatusOr<std::string> joint = ParseJointName(file, entry[0], label);
  if (!joint.ok()) return joint.status();
  table.joint = *joint;
  const YAML::Node rows = entry[1];
  if (!rows.IsSequence()) {
    return ErrorAt(file, rows,
                   absl::StrCat(table.joint, ": expected a list of [raw, angle_deg] rows, found ",
                                Describe(rows)));
  }
  for (size_t i = 0; i < rows.size(); ++i) {
    const YAML::Node row = rows[i];
    const std::string what = absl::StrCat(table.joint, " row ", i + 1);
    if (!row.IsSequence() || row.size() != 2) {
      return ErrorAt(
          file, row,
          absl::StrCat(what, ": expected a pair [raw, angle_deg], found ", Describe(row)));
    }
    absl::StatusOr<double> raw = ParseNumber(file, row[0], what + " raw");
    if (!raw.ok()) return raw.status();
    absl::StatusOr<double> angle = ParseNumber(file, row[1], what + " angle");
    if (!angle.ok()) return angle.status();
    table.points.push_back({*raw, *angle, LineOf(row)});
  }
  return table;
}

// [["THJ4", "THJ5"], [[[raw1, raw2], angle1, angle2], ...]]
absl::StatusOr<ShadowCoupledEntry> ParseCoupled(absl::string_view file, const YAML::Node& entry,
                                                int index) {
  const std::string label = absl::StrCat(kKeyCoupled, "[", index, "]");
  constexpr char kForm[] = "[[JOINT1, JOINT2], [[[raw1, raw2], angle1, angle2], ...]]";
  if (entry.IsSequence() && entry.size() == 2 && entry[0].IsScalar() && entry[1].IsScalar()) {
    // Seen in Shadow's own test data; the driver cannot read it.
    return ErrorAt(file, entry,
                   absl::StrCat(label, ": a joint pair without its rows; each entry is ", kForm,
                                " (the pair and its rows inside one more list)"));
  }
  if (!entry.IsSequence() || entry.size() != 2 || !entry[0].IsSequence() || entry[0].size() != 2) {
    return ErrorAt(file, entry,
                   absl::StrCat(label, ": expected ", kForm, ", found ", Describe(entry)));
  }
  ShadowCoupledEntry coupled;
  coupled.line = LineOf(entry);
  for (int k = 0; k < 2; ++k) {
    absl::StatusOr<std::string> joint = ParseJointName(file, entry[0][k], label);
    if (!joint.ok()) return joint.status();
    coupled.joints[k] = *joint;
  }
  if (coupled.joints[0] == coupled.joints[1]) {
    return ErrorAt(file, entry,
                   absl::StrCat(label, ": couples ", coupled.joints[0], " with itself"));
  }
  const std::string pair = absl::StrCat(coupled.joints[0], "+", coupled.joints[1]);
  const YAML::Node rows = entry[1];
  if (!rows.IsSequence()) {
    return ErrorAt(file, rows,
                   absl::StrCat(pair,
                                ": expected a list of [[raw1, raw2], angle1, angle2] rows, "
                                "found ",
                                Describe(rows)));
  }
  for (size_t i = 0; i < rows.size(); ++i) {
    const YAML::Node row = rows[i];
    const std::string what = absl::StrCat(pair, " row ", i + 1);
    if (!row.IsSequence() || row.size() != 3 || !row[0].IsSequence() || row[0].size() != 2) {
      return ErrorAt(
          file, row,
          absl::StrCat(what, ": expected [[raw1, raw2], angle1, angle2], found ", Describe(row)));
    }
    ShadowCoupledPoint point;
    point.line = LineOf(row);
    for (int k = 0; k < 2; ++k) {
      absl::StatusOr<double> raw = ParseNumber(file, row[0][k], absl::StrCat(what, " raw", k + 1));
      if (!raw.ok()) return raw.status();
      absl::StatusOr<double> angle =
          ParseNumber(file, row[1 + k], absl::StrCat(what, " angle", k + 1));
      if (!angle.ok()) return angle.status();
      point.raw[k] = *raw;
      point.angle_deg[k] = *angle;
    }
    coupled.points.push_back(point);
  }
  return coupled;
}

// What splitting coupled entry `entry` gives joint k: a table, or a 2-D defect.
struct SplitOutcome {
  std::optional<ShadowJointTable> table;
  std::optional<ShadowTableDefect> defect;
  std::optional<ShadowWarning> warning;
};

SplitOutcome SplitCoupled(absl::string_view file, const ShadowCoupledEntry& entry, int k) {
  const std::string& joint = entry.joints[k];
  const std::string& other = entry.joints[1 - k];
  const std::string prefix = DefectPrefix(file, entry.line, joint);
  const std::string source =
      absl::StrCat("the coupled entry [", entry.joints[0], ", ", entry.joints[1], "]");
  ShadowJointTable table;
  table.joint = joint;
  table.line = entry.line;
  table.coupled_with = other;

  // Rows grouped by this joint's jig angle, in order of first appearance.
  struct Group {
    double angle_deg;
    int line;
    std::vector<double> raws;
  };
  std::vector<Group> groups;
  for (const ShadowCoupledPoint& p : entry.points) {
    auto it = std::find_if(groups.begin(), groups.end(),
                           [&](const Group& g) { return g.angle_deg == p.angle_deg[k]; });
    if (it == groups.end()) {
      groups.push_back({p.angle_deg[k], p.line, {}});
      it = groups.end() - 1;
    }
    it->raws.push_back(p.raw[k]);
  }
  SplitOutcome out;
  if (groups.size() < 2) {
    // Nothing to merge: the table's own defects (flat, too few) say why.
    for (const ShadowCoupledPoint& p : entry.points) {
      table.points.push_back({p.raw[k], p.angle_deg[k], p.line});
    }
    out.table = std::move(table);
    return out;
  }
  std::vector<ShadowPoint> merged;  // group order
  std::vector<double> deviation;    // largest |raw - mean| per group
  for (const Group& g : groups) {
    double sum = 0;
    for (double r : g.raws) sum += r;
    const double mean = sum / g.raws.size();
    double dev = 0;
    for (double r : g.raws) dev = std::max(dev, std::abs(r - mean));
    merged.push_back({mean, g.angle_deg, g.line});
    deviation.push_back(dev);
  }
  std::vector<size_t> order(merged.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(),
                   [&](size_t a, size_t b) { return merged[a].raw < merged[b].raw; });
  std::vector<ShadowPoint> sorted;
  for (size_t i : order) sorted.push_back(merged[i]);
  const double direction = sorted.back().angle_deg - sorted.front().angle_deg;
  bool function = direction != 0;
  for (size_t i = 1; i < sorted.size() && function; ++i) {
    function = sorted[i].raw > sorted[i - 1].raw &&
               (sorted[i].angle_deg - sorted[i - 1].angle_deg) * direction > 0;
  }
  const std::string two_d = absl::StrCat(
      ": the calibration is truly 2-D (Shadow's driver reads both angles from both raws) and "
      "calib's one table per joint cannot represent it");
  if (!function) {
    out.defect = ShadowTableDefect{
        joint, entry.line, ShadowDefect::kTwoDimensional,
        absl::StrCat(prefix, "in ", source, ", the angle is not a monotonic function of ", joint,
                     "'s own raw value (mean raw per jig angle, in raw order: ", Rows(sorted), ")",
                     two_d)};
    return out;
  }
  // Cross-talk: the row farthest from its group's mean, in degrees at the
  // steeper neighbouring segment of the merged table.
  double worst_deg = 0;
  size_t worst = 0;
  for (size_t s = 0; s < order.size(); ++s) {
    double deg_per_count = 0;
    for (size_t n = (s == 0 ? 0 : s - 1); n <= s + 1 && n < order.size(); ++n) {
      if (n == s) continue;
      deg_per_count = std::max(deg_per_count, std::abs((sorted[n].angle_deg - sorted[s].angle_deg) /
                                                       (sorted[n].raw - sorted[s].raw)));
    }
    const double error_deg = deviation[order[s]] * deg_per_count;
    if (error_deg > worst_deg) {
      worst_deg = error_deg;
      worst = order[s];
    }
  }
  if (worst_deg > kCoupledCrossTalkToleranceDeg) {
    const auto [low, high] =
        std::minmax_element(groups[worst].raws.begin(), groups[worst].raws.end());
    out.defect = ShadowTableDefect{
        joint, entry.line, ShadowDefect::kTwoDimensional,
        absl::StrCat(prefix, "in ", source, ", at ", Num(groups[worst].angle_deg),
                     " deg its raw spans ", Num(*low), "..", Num(*high), " as ", other,
                     " moves: up to ", Num(std::round(worst_deg * 100) / 100),
                     " deg of cross-talk (tolerance ", Num(kCoupledCrossTalkToleranceDeg), " deg)",
                     two_d)};
    return out;
  }
  table.points = merged;
  out.table = std::move(table);
  out.warning = ShadowWarning{
      joint, entry.line,
      absl::StrCat(prefix, "split from ", source, ": ", entry.points.size(), " rows -> ",
                   merged.size(), " points of ", joint, "'s own raw -> angle (cross-talk at most ",
                   Num(std::round(worst_deg * 1000) / 1000), " deg)")};
  return out;
}

absl::StatusOr<ShadowCalibrationFile> ParseTree(const YAML::Node& root, absl::string_view file) {
  ShadowCalibrationFile out;
  out.file_name = std::string(file);
  if (root.IsNull()) return absl::InvalidArgumentError(absl::StrCat(file, ": the file is empty"));
  if (!root.IsMap()) {
    return ErrorAt(file, root,
                   absl::StrCat("expected a mapping with ", kKeyTables, " (and optionally ",
                                kKeyCoupled, "), found ", Describe(root)));
  }
  std::map<std::string, int> key_lines;
  for (const auto& item : root) {
    const std::string key = item.first.IsScalar() ? item.first.Scalar() : "";
    if (auto [it, inserted] = key_lines.emplace(key, LineOf(item.first)); !inserted) {
      return ErrorAt(
          file, item.first,
          absl::StrCat("key '", key, "' appears twice (first on line ", it->second, ")"));
    }
    const YAML::Node& value = item.second;
    if (key != kKeyTables && key != kKeyCoupled) {
      out.warnings.push_back({"", LineOf(item.first),
                              absl::StrCat(Where(file, item.first.Mark()), "key '", key,
                                           "' is not a calibration key; ignored")});
      continue;
    }
    if (value.IsNull()) continue;  // "sr_calibrations:" with nothing after it
    if (!value.IsSequence()) {
      return ErrorAt(file, value, absl::StrCat(key, ": expected a list, found ", Describe(value)));
    }
    for (size_t i = 0; i < value.size(); ++i) {
      if (key == kKeyTables) {
        absl::StatusOr<ShadowJointTable> table = ParseTable(file, value[i], static_cast<int>(i));
        if (!table.ok()) return table.status();
        out.joints.push_back(*std::move(table));
      } else {
        absl::StatusOr<ShadowCoupledEntry> coupled =
            ParseCoupled(file, value[i], static_cast<int>(i));
        if (!coupled.ok()) return coupled.status();
        out.coupled.push_back(*std::move(coupled));
      }
    }
  }
  if (key_lines.count(kKeyTables) == 0 && key_lines.count(kKeyCoupled) == 0) {
    return absl::InvalidArgumentError(
        absl::StrCat(file, ": no ", kKeyTables, " or ", kKeyCoupled, " key"));
  }
  if (out.joints.empty() && out.coupled.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(file, ": no joint calibrations in the file"));
  }

  // One calibration per joint in each section, as the driver keys them by name.
  std::map<std::string, int> table_line, coupled_line;
  std::map<std::string, std::pair<size_t, int>> coupled_slot;  // entry index, k
  for (const ShadowJointTable& t : out.joints) {
    if (auto [it, inserted] = table_line.emplace(t.joint, t.line); !inserted) {
      return absl::InvalidArgumentError(absl::StrCat(file, ":", t.line, ": ", t.joint,
                                                     ": listed twice in ", kKeyTables, " (lines ",
                                                     it->second, " and ", t.line, ")"));
    }
  }
  for (size_t e = 0; e < out.coupled.size(); ++e) {
    for (int k = 0; k < 2; ++k) {
      const std::string& joint = out.coupled[e].joints[k];
      if (auto [it, inserted] = coupled_line.emplace(joint, out.coupled[e].line); !inserted) {
        return absl::InvalidArgumentError(
            absl::StrCat(file, ":", out.coupled[e].line, ": ", joint, ": listed twice in ",
                         kKeyCoupled, " (lines ", it->second, " and ", out.coupled[e].line, ")"));
      }
      coupled_slot[joint] = {e, k};
    }
  }

  // The tables the import uses; coupled calibrations win, as in the driver.
  std::set<std::string> emitted;
  auto emit_coupled = [&](const std::string& joint) {
    const auto [e, k] = coupled_slot.at(joint);
    SplitOutcome split = SplitCoupled(file, out.coupled[e], k);
    if (split.table) out.tables.push_back(*std::move(split.table));
    if (split.defect) out.defects.push_back(*std::move(split.defect));
    if (split.warning) out.warnings.push_back(*std::move(split.warning));
    emitted.insert(joint);
  };
  for (const ShadowJointTable& t : out.joints) {
    if (coupled_slot.count(t.joint) == 0) {
      out.tables.push_back(t);
      continue;
    }
    out.warnings.push_back({t.joint, t.line,
                            absl::StrCat(DefectPrefix(file, t.line, t.joint), "also in ",
                                         kKeyCoupled, " (line ", coupled_line[t.joint],
                                         "); like Shadow's driver, the coupled calibration is "
                                         "used and this table ignored")});
    emit_coupled(t.joint);
  }
  for (const ShadowCoupledEntry& c : out.coupled) {
    for (const std::string& joint : c.joints) {
      if (emitted.count(joint) == 0) emit_coupled(joint);
    }
  }
  for (const ShadowJointTable& t : out.tables) {
    for (ShadowTableDefect& d : FindTableDefects(t, file)) out.defects.push_back(std::move(d));
  }
  std::stable_sort(out.defects.begin(), out.defects.end(),
                   [](const auto& a, const auto& b) { return a.line < b.line; });
  std::stable_sort(out.warnings.begin(), out.warnings.end(),
                   [](const auto& a, const auto& b) { return a.line < b.line; });
  return out;
}

}  // namespace

absl::StatusOr<ShadowCalibrationFile> ParseShadowCalibration(absl::string_view text,
                                                             absl::string_view file_name) {
  // yaml-cpp reports errors by throwing; nothing may escape this library.
  try {
    const YAML::Node root = YAML::Load(std::string(text));
    return ParseTree(root, file_name);
  } catch (const YAML::Exception& e) {
    return absl::InvalidArgumentError(absl::StrCat(Where(file_name, e.mark), e.msg));
  }
}

absl::StatusOr<ShadowCalibrationFile> LoadShadowCalibration(const std::string& path) {
  absl::StatusOr<std::string> text = ReadFileToString(path);
  if (!text.ok()) return text.status();
  return ParseShadowCalibration(*text, path);
}

}  // namespace calib::formats
