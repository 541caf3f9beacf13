// Defects, repair and import of Shadow calibration tables (the part of
// shadow_calibration.h after parsing).
#include <algorithm>
#include <cmath>
#include <map>
#include <optional>
#include <set>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "calib/check.h"
#include "formats/shadow_calibration.h"
#include "formats/shadow_calibration_internal.h"

namespace calib::formats {
namespace {

using internal::DefectPrefix;
using internal::kMinPoints;
using internal::Num;
using internal::Row;
using internal::Rows;

// A monotonic-defect message lists every row of tables up to this size, and
// only the rows around each turn of longer ones (exported tables are long).
constexpr size_t kMaxListedRows = 12;

// "rises then falls" for step signs + - (zeros ignored).
std::string TurnPattern(const std::vector<int>& signs) {
  std::vector<std::string> words;
  int last = 0;
  for (int s : signs) {
    if (s == 0 || s == last) continue;
    words.push_back(s > 0 ? "rises" : "falls");
    last = s;
  }
  return absl::StrJoin(words, " then ");
}

// A ROS-style prefix ("rh_FFJ1") is the usual reason names differ: the
// first sensor that ends with a file joint's name, as a hint.
std::string PrefixHint(const std::vector<std::pair<const ShadowJointTable*, std::string>>& joints,
                       const std::vector<std::string>& sensors, const std::string& prefix) {
  for (const auto& [table, joint] : joints) {
    for (const std::string& s : sensors) {
      if (s.size() > joint.size() && s.compare(s.size() - joint.size(), joint.size(), joint) == 0 &&
          prefix + joint != s) {
        return absl::StrCat("; the robot has ", s, " for the file's ", joint,
                            ": a joint-name prefix (\"", s.substr(0, s.size() - joint.size()),
                            "\")?");
      }
    }
  }
  return "";
}

}  // namespace

bool IsRepairable(ShadowDefect kind) {
  switch (kind) {
    case ShadowDefect::kRawOutOfRange:
    case ShadowDefect::kDuplicatePoint:
    case ShadowDefect::kDuplicateRaw:
    case ShadowDefect::kNotStrictlyMonotonic:
    case ShadowDefect::kNotMonotonic:
      return true;
    case ShadowDefect::kTooFewPoints:
    case ShadowDefect::kFlat:
    case ShadowDefect::kTwoDimensional:
      return false;
  }
  return false;
}

std::vector<ShadowTableDefect> FindTableDefects(const ShadowJointTable& table,
                                                absl::string_view file_name) {
  std::vector<ShadowTableDefect> defects;
  const std::string prefix = DefectPrefix(file_name, table.line, table.joint);
  auto add = [&](ShadowDefect kind, const std::string& problem) {
    defects.push_back({table.joint, table.line, kind, absl::StrCat(prefix, problem)});
  };
  const size_t n = table.points.size();
  if (n < kMinPoints) {
    add(ShadowDefect::kTooFewPoints,
        absl::StrCat("has ", n, n == 1 ? " row (" + Rows(table.points) + ")" : " rows",
                     "; need at least ", kMinPoints));
    return defects;
  }
  std::vector<ShadowPoint> usable, outside;
  for (const ShadowPoint& p : table.points) {
    (p.raw < 0 || p.raw > kShadowMaxRaw ? outside : usable).push_back(p);
  }
  if (!outside.empty()) {
    add(ShadowDefect::kRawOutOfRange,
        absl::StrCat(Rows(outside), ": outside the raw range 0..", Num(kShadowMaxRaw)));
  }
  if (usable.size() < kMinPoints) return defects;
  if (std::all_of(usable.begin(), usable.end(),
                  [&](const ShadowPoint& p) { return p.angle_deg == usable[0].angle_deg; })) {
    add(ShadowDefect::kFlat,
        absl::StrCat("flat table: every row is at ", Num(usable[0].angle_deg), " deg (",
                     Rows(usable),
                     "), no calibration; Shadow's tools write such a table for a "
                     "joint they did not calibrate"));
    return defects;
  }
  std::stable_sort(usable.begin(), usable.end(),
                   [](const ShadowPoint& a, const ShadowPoint& b) { return a.raw < b.raw; });
  // Equal raws: repeated rows, or one raw with two angles. The ordering
  // checks then use the first row (file order) of each raw.
  std::vector<ShadowPoint> distinct;
  std::vector<std::string> repeats, conflicts;
  for (size_t i = 0; i < usable.size();) {
    size_t end = i;
    while (end < usable.size() && usable[end].raw == usable[i].raw) ++end;
    distinct.push_back(usable[i]);
    std::map<double, int> angle_counts;
    for (size_t k = i; k < end; ++k) ++angle_counts[usable[k].angle_deg];
    for (const auto& [angle, count] : angle_counts) {
      if (count > 1) {
        repeats.push_back(
            absl::StrCat("[", Num(usable[i].raw), ", ", Num(angle), "] appears ", count, " times"));
      }
    }
    if (angle_counts.size() > 1) {
      std::vector<std::string> angles;
      for (const auto& entry : angle_counts) angles.push_back(Num(entry.first) + " deg");
      conflicts.push_back(absl::StrCat("raw ", Num(usable[i].raw), " has ", angle_counts.size(),
                                       " angles (", absl::StrJoin(angles, ", "), ")"));
    }
    i = end;
  }
  if (!repeats.empty()) {
    add(ShadowDefect::kDuplicatePoint,
        absl::StrCat("repeated row: ", absl::StrJoin(repeats, "; ")));
  }
  if (!conflicts.empty()) {
    add(ShadowDefect::kDuplicateRaw,
        absl::StrCat(absl::StrJoin(conflicts, "; "), "; raw values must be distinct"));
  }
  std::vector<int> signs;
  std::vector<std::string> level;
  for (size_t i = 1; i < distinct.size(); ++i) {
    const double step = distinct[i].angle_deg - distinct[i - 1].angle_deg;
    signs.push_back(step > 0 ? 1 : step < 0 ? -1 : 0);
    if (step == 0) {
      level.push_back(absl::StrCat("the angle stays at ", Num(distinct[i].angle_deg),
                                   " deg from raw ", Num(distinct[i - 1].raw), " to raw ",
                                   Num(distinct[i].raw)));
    }
  }
  if (!level.empty()) {
    add(ShadowDefect::kNotStrictlyMonotonic,
        absl::StrCat("not strictly monotonic: ", absl::StrJoin(level, "; ")));
  }
  const std::string pattern = TurnPattern(signs);
  if (pattern.find(" then ") != std::string::npos) {
    // Long tables: the rows on either side of each turn.
    std::vector<bool> shown;
    if (distinct.size() > kMaxListedRows) {
      shown.assign(distinct.size(), false);
      int last = 0;
      for (size_t i = 0; i < signs.size(); ++i) {
        if (signs[i] == 0) continue;
        if (last != 0 && signs[i] != last) {
          for (size_t k = (i == 0 ? 0 : i - 1); k <= i + 1; ++k) shown[k] = true;
        }
        last = signs[i];
      }
    }
    add(ShadowDefect::kNotMonotonic, absl::StrCat("not monotonic: ", Rows(distinct, shown),
                                                  " (in raw order; the angle ", pattern, ")"));
  }
  return defects;
}

ShadowRepair RepairShadowTable(const ShadowJointTable& table) {
  ShadowRepair repair;
  repair.joint = table.joint;
  repair.line = table.line;
  // Candidates in raw order (ties in file order); out-of-range rows never stay.
  std::vector<size_t> order;
  for (size_t i = 0; i < table.points.size(); ++i) {
    const double raw = table.points[i].raw;
    if (raw >= 0 && raw <= kShadowMaxRaw) order.push_back(i);
  }
  std::stable_sort(order.begin(), order.end(),
                   [&](size_t a, size_t b) { return table.points[a].raw < table.points[b].raw; });
  std::set<size_t> keep;
  if (!order.empty()) {
    const auto [min_it, max_it] = std::minmax_element(
        order.begin(), order.end(),
        [&](size_t a, size_t b) { return table.points[a].angle_deg < table.points[b].angle_deg; });
    const double min_angle = table.points[*min_it].angle_deg;
    const double max_angle = table.points[*max_it].angle_deg;
    const ShadowPoint& first = table.points[order.front()];
    const ShadowPoint& last = table.points[order.back()];
    // Longest chain first, then the most end-angle rows (lexicographic).
    using Score = std::pair<int, int>;
    struct Chain {
      Score score;
      std::vector<size_t> rows;  // positions in `order`
    };
    auto best_chain = [&](int direction) {
      const size_t n = order.size();
      std::vector<Score> score(n);
      std::vector<int> previous(n, -1);
      for (size_t i = 0; i < n; ++i) {
        const ShadowPoint& p = table.points[order[i]];
        const int end = (p.angle_deg == min_angle || p.angle_deg == max_angle) ? 1 : 0;
        score[i] = {1, end};
        for (size_t j = 0; j < i; ++j) {
          const ShadowPoint& q = table.points[order[j]];
          if (!(q.raw < p.raw) || !((p.angle_deg - q.angle_deg) * direction > 0)) continue;
          const Score candidate{score[j].first + 1, score[j].second + end};
          if (candidate > score[i]) {
            score[i] = candidate;
            previous[i] = static_cast<int>(j);
          }
        }
      }
      Chain chain;
      int at = static_cast<int>(std::max_element(score.begin(), score.end()) - score.begin());
      chain.score = score[at];
      for (; at >= 0; at = previous[at]) chain.rows.push_back(static_cast<size_t>(at));
      return chain;
    };
    const Chain rising = best_chain(+1), falling = best_chain(-1);
    // Equal chains: the direction of the table as a whole.
    const bool use_rising = rising.score != falling.score ? rising.score > falling.score
                                                          : last.angle_deg - first.angle_deg >= 0;
    for (size_t position : (use_rising ? rising : falling).rows) keep.insert(order[position]);
  }
  for (size_t i = 0; i < table.points.size(); ++i) {
    (keep.count(i) > 0 ? repair.kept : repair.dropped).push_back(table.points[i]);
  }
  CALIB_CHECK(repair.kept.size() + repair.dropped.size() == table.points.size());
  return repair;
}

std::string FormatRepair(const ShadowRepair& repair) {
  const size_t total = repair.kept.size() + repair.dropped.size();
  return absl::StrCat(repair.joint, " (line ", repair.line, "): dropped ", repair.dropped.size(),
                      " of ", total, " rows: ", Rows(repair.dropped), "; kept ", repair.kept.size(),
                      ": ", Rows(repair.kept));
}

absl::StatusOr<ShadowImportSummary> ImportShadowCalibration(const ShadowCalibrationFile& file,
                                                            const ShadowImportOptions& options,
                                                            calib::v1::RobotConfig& config) {
  const std::string& name = file.file_name;
  std::map<std::string, int> sensor_index;
  for (int i = 0; i < config.sensors_size(); ++i) {
    sensor_index.emplace(config.sensors(i).joint(), i);
  }
  std::map<std::string, int> file_lines;  // every joint the file mentions
  for (const ShadowJointTable& t : file.joints) file_lines.emplace(t.joint, t.line);
  for (const ShadowCoupledEntry& c : file.coupled) {
    for (const std::string& joint : c.joints) file_lines.emplace(joint, c.line);
  }
  std::vector<std::string> problems;
  const std::set<std::string> skip(options.skip_joints.begin(), options.skip_joints.end());
  for (const std::string& joint : options.skip_joints) {
    if (file_lines.count(joint) == 0) {
      problems.push_back(
          absl::StrCat(name, ": asked to skip ", joint, ", which the file does not calibrate"));
    }
  }

  ShadowImportSummary summary;
  std::map<int, std::vector<ShadowPoint>> new_tables;  // by sensor index
  std::vector<std::string> unknown;
  std::set<std::string> has_table;
  // Joints the file calibrates, with a table or (2-D coupled) without one.
  std::vector<std::pair<const ShadowJointTable*, std::string>> joints;
  for (const ShadowJointTable& t : file.tables) {
    joints.emplace_back(&t, t.joint);
    has_table.insert(t.joint);
  }
  for (const ShadowTableDefect& d : file.defects) {
    if (has_table.insert(d.joint).second) joints.emplace_back(nullptr, d.joint);
  }
  for (const auto& [table, joint] : joints) {
    const std::string robot_joint = options.joint_prefix + joint;
    if (skip.count(joint) > 0) {
      summary.skipped.push_back(joint);
      continue;
    }
    auto sensor = sensor_index.find(robot_joint);
    if (sensor == sensor_index.end()) {
      unknown.push_back(absl::StrCat(robot_joint, " (line ", file_lines[joint], ")"));
      continue;
    }
    std::vector<const ShadowTableDefect*> defects;
    bool repairable = true;
    for (const ShadowTableDefect& d : file.defects) {
      if (d.joint != joint) continue;
      defects.push_back(&d);
      repairable = repairable && IsRepairable(d.kind);
    }
    if (defects.empty()) {
      new_tables[sensor->second] = table->points;
      continue;
    }
    if (!options.repair_tables || !repairable) {
      for (const ShadowTableDefect* d : defects) {
        if (!options.repair_tables || !IsRepairable(d->kind)) problems.push_back(d->message);
      }
      continue;
    }
    CALIB_CHECK(table != nullptr) << joint << ": only 2-D entries lack a table";
    ShadowRepair repair = RepairShadowTable(*table);
    repair.joint = robot_joint;
    if (repair.kept.size() < kMinPoints) {
      problems.push_back(absl::StrCat(
          DefectPrefix(name, table->line, joint), "a repair would keep only ", repair.kept.size(),
          repair.kept.size() == 1 ? " row" : " rows", "; need at least ", kMinPoints));
      continue;
    }
    new_tables[sensor->second] = repair.kept;
    summary.repairs.push_back(std::move(repair));
  }
  if (!unknown.empty()) {
    std::string problem =
        absl::StrCat(name, ": the robot has no sensor for ", absl::StrJoin(unknown, ", "));
    std::vector<std::string> sensors;
    for (const v1::JointSensor& s : config.sensors()) sensors.push_back(s.joint());
    if (new_tables.empty()) {
      absl::StrAppend(&problem,
                      " (its sensors: ", sensors.empty() ? "none" : absl::StrJoin(sensors, ", "),
                      ")");
    }
    absl::StrAppend(&problem, PrefixHint(joints, sensors, options.joint_prefix));
    problems.push_back(std::move(problem));
  }
  if (!problems.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(name, ": ", problems.size(), problems.size() == 1 ? " problem" : " problems",
                     "; nothing imported:\n  ", absl::StrJoin(problems, "\n  ")));
  }
  for (const auto& [index, points] : new_tables) {
    v1::JointSensor* sensor = config.mutable_sensors(index);
    sensor->clear_manual_calibration();
    for (const ShadowPoint& p : points) {
      v1::CalibrationPoint* row = sensor->add_manual_calibration();
      row->set_raw(p.raw);
      row->set_angle_deg(p.angle_deg);
    }
  }
  for (int i = 0; i < config.sensors_size(); ++i) {
    (new_tables.count(i) > 0 ? summary.imported : summary.kept_existing)
        .push_back(config.sensors(i).joint());
  }
  for (const ShadowWarning& w : file.warnings) summary.warnings.push_back(w.message);
  return summary;
}

}  // namespace calib::formats
