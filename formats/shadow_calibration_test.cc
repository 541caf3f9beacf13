#include "formats/shadow_calibration.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <random>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "calib/fit/manual_calibration.h"
#include "client/config_file.h"
#include "server/calibration_export.h"

namespace calib::formats {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::SizeIs;
using ::testing::StartsWith;

constexpr char kData[] = "formats/testdata/shadow/";

std::string Msg(const absl::Status& status) { return std::string(status.message()); }

ShadowImportOptions Options(bool repair, std::vector<std::string> skip = {},
                            std::string prefix = "") {
  ShadowImportOptions options;
  options.repair_tables = repair;
  options.skip_joints = std::move(skip);
  options.joint_prefix = std::move(prefix);
  return options;
}

ShadowJointTable NamedTable(const std::string& joint, int line) {
  ShadowJointTable table;
  table.joint = joint;
  table.line = line;
  return table;
}

ShadowCalibrationFile LoadOrDie(const std::string& name) {
  absl::StatusOr<ShadowCalibrationFile> file = LoadShadowCalibration(absl::StrCat(kData, name));
  EXPECT_TRUE(file.ok()) << file.status();
  return file.ok() ? *std::move(file) : ShadowCalibrationFile{};
}

ShadowCalibrationFile ParseOrDie(const std::string& text) {
  absl::StatusOr<ShadowCalibrationFile> file = ParseShadowCalibration(text, "c.yaml");
  EXPECT_TRUE(file.ok()) << file.status();
  return file.ok() ? *std::move(file) : ShadowCalibrationFile{};
}

// [[raw, angle], ...] of a table, for compact comparisons.
std::vector<std::pair<double, double>> Pairs(const std::vector<ShadowPoint>& points) {
  std::vector<std::pair<double, double>> pairs;
  for (const ShadowPoint& p : points) pairs.emplace_back(p.raw, p.angle_deg);
  return pairs;
}

std::vector<std::string> Messages(const std::vector<ShadowTableDefect>& defects) {
  std::vector<std::string> messages;
  for (const ShadowTableDefect& d : defects) messages.push_back(d.message);
  return messages;
}

const ShadowJointTable* Find(const std::vector<ShadowJointTable>& tables,
                             const std::string& joint) {
  for (const ShadowJointTable& t : tables) {
    if (t.joint == joint) return &t;
  }
  return nullptr;
}

calib::v1::RobotConfig BuiltinConfig() {
  absl::StatusOr<calib::v1::RobotConfig> config = client::LoadRobotConfig("models/shadow_hand/robot.json");
  EXPECT_TRUE(config.ok()) << config.status();
  return config.ok() ? *config : calib::v1::RobotConfig{};
}

const calib::v1::JointSensor& Sensor(const calib::v1::RobotConfig& config,
                                     const std::string& joint) {
  for (const calib::v1::JointSensor& s : config.sensors()) {
    if (s.joint() == joint) return s;
  }
  ADD_FAILURE() << "no sensor " << joint;
  return config.sensors(0);
}

std::vector<std::pair<double, double>> Pairs(const calib::v1::JointSensor& sensor) {
  std::vector<std::pair<double, double>> pairs;
  for (const calib::v1::CalibrationPoint& p : sensor.manual_calibration()) {
    pairs.emplace_back(p.raw(), p.angle_deg());
  }
  return pairs;
}

TEST(ShadowCalibrationTest, ReadsTheListFormWithLinesInFileOrder) {
  ShadowCalibrationFile file = LoadOrDie("list_form.yaml");
  ASSERT_THAT(file.joints, SizeIs(3));
  EXPECT_EQ(file.file_name, "formats/testdata/shadow/list_form.yaml");
  EXPECT_EQ(file.joints[0].joint, "FFJ3");
  EXPECT_EQ(file.joints[0].line, 4);
  EXPECT_THAT(Pairs(file.joints[0].points),
              ElementsAre(std::pair(3401.0, 0.0), std::pair(2712.0, 22.5), std::pair(2001.0, 45.0),
                          std::pair(1330.5, 67.5), std::pair(644.0, 90.0)));
  // Single quotes, one row per line: each row has its own line.
  const ShadowJointTable& ffj4 = file.joints[1];
  EXPECT_EQ(ffj4.joint, "FFJ4");
  EXPECT_EQ(ffj4.line, 5);
  ASSERT_THAT(ffj4.points, SizeIs(5));
  for (int i = 0; i < 5; ++i) EXPECT_EQ(ffj4.points[i].line, 5 + i);
  EXPECT_EQ(file.joints[2].joint, "WRJ2");
  EXPECT_TRUE(file.coupled.empty());
  EXPECT_THAT(Messages(file.defects), ElementsAre());
  EXPECT_TRUE(file.warnings.empty());
  ASSERT_THAT(file.tables, SizeIs(3));
  EXPECT_EQ(file.tables[1].joint, "FFJ4");
}

TEST(ShadowCalibrationTest, ReadsThePythonDictFormLikeTheListForm) {
  ShadowCalibrationFile list = LoadOrDie("list_form.yaml");
  ShadowCalibrationFile dict = LoadOrDie("dict_form.yaml");
  ASSERT_THAT(dict.joints, SizeIs(3));
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(dict.joints[i].joint, list.joints[i].joint);
    EXPECT_EQ(dict.joints[i].line, i + 2);
    // 1620.00000000000001 is the double 1620.
    EXPECT_EQ(Pairs(dict.joints[i].points), Pairs(list.joints[i].points));
  }
  EXPECT_TRUE(dict.defects.empty());
}

TEST(ShadowCalibrationTest, ReadsBlockListsAndCoupledOnlyFiles) {
  ShadowCalibrationFile block = ParseOrDie(
      "sr_calibrations:\n"
      "  - - FFJ3\n"
      "    - [[3400, 0], [640, 90]]\n");
  ASSERT_THAT(block.tables, SizeIs(1));
  EXPECT_EQ(block.tables[0].line, 2);
  EXPECT_THAT(Pairs(block.tables[0].points),
              ElementsAre(std::pair(3400.0, 0.0), std::pair(640.0, 90.0)));

  ShadowCalibrationFile coupled = ParseOrDie(
      "sr_calibrations_coupled: [[[A, B], [[[1, 10], 0, 0], [[2, 20], 10, 10]]]]\n"
      "version: 2\n");
  EXPECT_THAT(coupled.tables, SizeIs(2));
  ASSERT_THAT(coupled.warnings, SizeIs(3));
  EXPECT_EQ(coupled.warnings[2].message,
            "c.yaml:2:1: key 'version' is not a calibration key; ignored");
}

struct HardError {
  std::string text;
  std::string message;
};

TEST(ShadowCalibrationTest, MalformedFilesAreErrorsNamingLineAndColumn) {
  const std::vector<HardError> cases = {
      {"sr_calibrations: [\n  [\"FFJ1\", [[1, 2], [3, 4]]\n",
       "c.yaml:3:1: end of sequence flow not found"},
      {"", "c.yaml: the file is empty"},
      {"[1, 2]\n",
       "c.yaml:1:1: expected a mapping with sr_calibrations (and optionally "
       "sr_calibrations_coupled), found a list of 2"},
      {"calibrations: []\n", "c.yaml: no sr_calibrations or sr_calibrations_coupled key"},
      {"sr_calibrations: []\n", "c.yaml: no joint calibrations in the file"},
      {"sr_calibrations: {FFJ1: 2}\n",
       "c.yaml:1:18: sr_calibrations: expected a list, found a mapping"},
      {"sr_calibrations: []\nsr_calibrations: []\n",
       "c.yaml:2:1: key 'sr_calibrations' appears twice (first on line 1)"},
      {"sr_calibrations: [\n  [\"FFJ1\"],\n]\n",
       "c.yaml:2:3: sr_calibrations[0]: expected [JOINT, [[raw, angle_deg], ...]], found a list of "
       "1"},
      {"sr_calibrations: [[[FFJ1], [[1, 2], [3, 4]]]]\n",
       "c.yaml:1:20: sr_calibrations[0]: expected a joint name, found a list of 1"},
      {"sr_calibrations: [[FFJ1, 12]]\n",
       "c.yaml:1:26: FFJ1: expected a list of [raw, angle_deg] rows, found '12'"},
      {"sr_calibrations: [\n[FFJ1, [[1, 2],\n        [3, 4, 5]]]]\n",
       "c.yaml:3:9: FFJ1 row 2: expected a pair [raw, angle_deg], found a list of 3"},
      {"sr_calibrations: [[FFJ1, [[1, 2], [abc, 4]]]]\n",
       "c.yaml:1:36: FFJ1 row 2 raw: 'abc' is not a number"},
      {"sr_calibrations: [[FFJ1, [[\"1200\", 2], [3, 4]]]]\n",
       "c.yaml:1:28: FFJ1 row 1 raw: \"1200\" is quoted, so a string, not a number"},
      {"sr_calibrations: [[FFJ1, [[1, .nan], [3, 4]]]]\n",
       "c.yaml:1:31: FFJ1 row 1 angle: .nan is not finite"},
      {"sr_calibrations: [[FFJ1, [[1, 2], [-inf, 4]]]]\n",
       "c.yaml:1:36: FFJ1 row 2 raw: -inf is not finite"},
      {"sr_calibrations: [[FFJ1, [[1, 2], [1e999, 4]]]]\n",
       "c.yaml:1:36: FFJ1 row 2 raw: '1e999' is not a number"},
      {"sr_calibrations: [\n[FFJ1, [[1, 2], [3, 4]]],\n[FFJ1, [[1, 2], [3, 5]]],\n]\n",
       "c.yaml:3: FFJ1: listed twice in sr_calibrations (lines 2 and 3)"},
      {"sr_calibrations_coupled: [\n  [\"THJ1\", \"THJ2\"], [[[0.0, 0.0], 0.0, 0.0]]\n]\n",
       "c.yaml:2:3: sr_calibrations_coupled[0]: a joint pair without its rows; each entry is "
       "[[JOINT1, JOINT2], [[[raw1, raw2], angle1, angle2], ...]] (the pair and its rows inside "
       "one more list)"},
      {"sr_calibrations_coupled: [[[A, A], []]]\n",
       "c.yaml:1:27: sr_calibrations_coupled[0]: couples A with itself"},
      {"sr_calibrations_coupled: [[[A, B], [[[1, 2], 3]]]]\n",
       "c.yaml:1:37: A+B row 1: expected [[raw1, raw2], angle1, angle2], found a list of 2"},
      {"sr_calibrations_coupled: [\n[[A, B], [[[1, 2], 3, 4]]],\n[[C, A], [[[1, 2], 3, 4]]]]\n",
       "c.yaml:3: A: listed twice in sr_calibrations_coupled (lines 2 and 3)"},
  };
  for (const HardError& c : cases) {
    absl::StatusOr<ShadowCalibrationFile> file = ParseShadowCalibration(c.text, "c.yaml");
    ASSERT_FALSE(file.ok()) << c.text;
    EXPECT_EQ(file.status().code(), absl::StatusCode::kInvalidArgument) << c.text;
    EXPECT_EQ(Msg(file.status()), c.message) << c.text;
  }
  EXPECT_EQ(LoadShadowCalibration("formats/testdata/shadow/missing.yaml").status().code(),
            absl::StatusCode::kNotFound);
}

TEST(ShadowCalibrationTest, NamesEveryDefectWithLineJointAndRows) {
  ShadowCalibrationFile file = LoadOrDie("defective.yaml");
  const std::string f = "formats/testdata/shadow/defective.yaml:";
  EXPECT_THAT(
      Messages(file.defects),
      ElementsAre(
          absl::StrCat(
              f,
              "3: FFJ2: not monotonic: raw 1162 -> 0 deg, 2164 -> 45 deg, 2612 -> 22.5 deg (in "
              "raw order; the angle rises then falls)"),
          absl::StrCat(
              f,
              "4: MFJ3: not strictly monotonic: the angle stays at 22.5 deg from raw 1927.85 to "
              "raw 1937.99"),
          absl::StrCat(f, "5: THJ2: repeated row: [2238, 15] appears 2 times"),
          absl::StrCat(
              f, "7: RFJ3: raw 2152 has 2 angles (22.5 deg, 30 deg); raw values must be distinct"),
          absl::StrCat(f, "8: LFJ5: raw 70000 -> 45 deg: outside the raw range 0..65535"),
          absl::StrCat(
              f,
              "9: FFJ1: flat table: every row is at 20 deg (raw 0 -> 20 deg, 1 -> 20 deg), no "
              "calibration; Shadow's tools write such a table for a joint they did not calibrate"),
          absl::StrCat(f, "10: WRJ1: has 1 row (raw 2578 -> -45 deg); need at least 2")));
  std::vector<ShadowDefect> kinds;
  for (const ShadowTableDefect& d : file.defects) kinds.push_back(d.kind);
  EXPECT_THAT(kinds, ElementsAre(ShadowDefect::kNotMonotonic, ShadowDefect::kNotStrictlyMonotonic,
                                 ShadowDefect::kDuplicatePoint, ShadowDefect::kDuplicateRaw,
                                 ShadowDefect::kRawOutOfRange, ShadowDefect::kFlat,
                                 ShadowDefect::kTooFewPoints));
}

TEST(ShadowCalibrationTest, LongTablesListOnlyTheRowsAroundEachTurn) {
  ShadowJointTable table = NamedTable("FFJ4", 7);
  for (int i = 0; i < 20; ++i) table.points.push_back({1000.0 + 100 * i, 2.0 * i, 7});
  table.points[10].angle_deg = 30;  // 1900 -> 18, 2000 -> 30, 2100 -> 22: up, down, up
  EXPECT_THAT(Messages(FindTableDefects(table, "t.yaml")),
              ElementsAre("t.yaml:7: FFJ4: not monotonic: raw ..., 1900 -> 18 deg, 2000 -> 30 deg, "
                          "2100 -> 22 deg, 2200 -> 24 deg, ... (in raw order; the angle rises then "
                          "falls then rises)"));
}

TEST(ShadowCalibrationTest, GuiGeneratedFileShowsItsFlatPlaceholders) {
  // Modelled on the sr_control_gui output in Shadow's sr_robot_lib config.
  ShadowCalibrationFile file = LoadOrDie("gui_generated.yaml");
  ASSERT_THAT(file.tables, SizeIs(7));
  EXPECT_EQ(file.tables[1].points[1].raw, 1944.51);
  std::vector<std::pair<std::string, ShadowDefect>> found;
  for (const ShadowTableDefect& d : file.defects) found.emplace_back(d.joint, d.kind);
  EXPECT_THAT(found, ElementsAre(std::pair("MFJ3", ShadowDefect::kNotStrictlyMonotonic),
                                 std::pair("FFJ4", ShadowDefect::kFlat),
                                 std::pair("WRJ1", ShadowDefect::kFlat),
                                 std::pair("WRJ2", ShadowDefect::kFlat)));
}

TEST(ShadowCalibrationTest, SrConfigStyleFileHasStaleZeroRowsThatRepairDrops) {
  // Modelled on shadow-robot/sr-config's rh calibration.yaml: each J2's
  // 0 deg row is left over from an older calibration.
  ShadowCalibrationFile file = LoadOrDie("sr_config_rh.yaml");
  ASSERT_THAT(file.tables, SizeIs(24));
  EXPECT_DOUBLE_EQ(Find(file.tables, "RFJ1")->points[4].raw, 237.57);
  std::vector<std::string> joints;
  for (const ShadowTableDefect& d : file.defects) {
    EXPECT_EQ(d.kind, ShadowDefect::kNotMonotonic) << d.message;
    joints.push_back(d.joint);
  }
  EXPECT_THAT(joints, ElementsAre("FFJ2", "MFJ2", "RFJ2", "LFJ2"));
  for (const std::string& joint : joints) {
    ShadowRepair repair = RepairShadowTable(*Find(file.tables, joint));
    ASSERT_THAT(repair.dropped, SizeIs(1)) << joint;
    EXPECT_EQ(repair.dropped[0].angle_deg, 0) << joint;
    EXPECT_THAT(repair.kept, SizeIs(4)) << joint;
  }
  EXPECT_EQ(FormatRepair(RepairShadowTable(*Find(file.tables, "FFJ2"))),
            "FFJ2 (line 3): dropped 1 of 5 rows: raw 1155.17 -> 0 deg; kept 4: raw 2666.3 -> "
            "22.5 deg, 2252.96 -> 45 deg, 1850.63 -> 67.5 deg, 1459.08 -> 90 deg");
}

ShadowJointTable Table(std::vector<std::pair<double, double>> rows) {
  ShadowJointTable table = NamedTable("J", 1);
  for (const auto& [raw, angle] : rows) table.points.push_back({raw, angle, 1});
  return table;
}

TEST(ShadowCalibrationTest, RepairKeepsTheJigEndpointsAmongEquallyLongChains) {
  // docs/formats.md §2: 1162 at 0, 2612 at 22.5, 2164 at 45. Any two rows are
  // monotonic; 0 and 45 deg are the jig's end positions.
  ShadowRepair repair = RepairShadowTable(Table({{1162, 0}, {2612, 22.5}, {2164, 45}}));
  EXPECT_THAT(Pairs(repair.kept), ElementsAre(std::pair(1162.0, 0.0), std::pair(2164.0, 45.0)));
  EXPECT_THAT(Pairs(repair.dropped), ElementsAre(std::pair(2612.0, 22.5)));
}

TEST(ShadowCalibrationTest, RepairDropsRepeatsOutOfRangeRowsAndTies) {
  ShadowRepair repeat = RepairShadowTable(Table({{1708, -30}, {2238, 15}, {2238, 15}, {2420, 30}}));
  EXPECT_THAT(Pairs(repeat.kept), ElementsAre(std::pair(1708.0, -30.0), std::pair(2238.0, 15.0),
                                              std::pair(2420.0, 30.0)));
  EXPECT_THAT(Pairs(repeat.dropped), ElementsAre(std::pair(2238.0, 15.0)));

  ShadowRepair outside = RepairShadowTable(Table({{-5, 0}, {1000, 10}, {70000, 20}, {2000, 30}}));
  EXPECT_THAT(Pairs(outside.dropped), ElementsAre(std::pair(-5.0, 0.0), std::pair(70000.0, 20.0)));

  // Equally long chains either way: the table's overall direction (falling).
  ShadowRepair tie = RepairShadowTable(Table({{1000, 10}, {2000, 20}, {3000, 0}}));
  EXPECT_THAT(Pairs(tie.kept), ElementsAre(std::pair(2000.0, 20.0), std::pair(3000.0, 0.0)));

  ShadowRepair flat = RepairShadowTable(Table({{0, 20}, {1, 20}}));
  EXPECT_THAT(flat.kept, SizeIs(1));
}

TEST(ShadowCalibrationTest, RepairDropsTheFewestRowsOfRandomTables) {
  std::mt19937 rng(7);
  std::uniform_int_distribution<int> raw(0, 12), angle(0, 6), size(2, 9);
  for (int trial = 0; trial < 300; ++trial) {
    std::vector<std::pair<double, double>> rows;
    const int n = size(rng);
    for (int i = 0; i < n; ++i) rows.emplace_back(100.0 * raw(rng), 15.0 * angle(rng));
    ShadowRepair repair = RepairShadowTable(Table(rows));
    ASSERT_EQ(repair.kept.size() + repair.dropped.size(), rows.size());
    // The most rows any valid table keeps, by brute force.
    size_t best = 1;
    for (int mask = 1; mask < (1 << n); ++mask) {
      std::vector<calib::CalibrationPoint> subset;
      for (int i = 0; i < n; ++i) {
        if (mask & (1 << i)) subset.push_back({rows[i].first, rows[i].second});
      }
      if (subset.size() > best && fit::PiecewiseLinearCalibration::Validate(subset).ok()) {
        best = subset.size();
      }
    }
    EXPECT_EQ(repair.kept.size(), best) << "trial " << trial;
    if (repair.kept.size() >= 2) {
      std::vector<calib::CalibrationPoint> kept;
      for (const ShadowPoint& p : repair.kept) kept.push_back({p.raw, p.angle_deg});
      EXPECT_TRUE(fit::PiecewiseLinearCalibration::Validate(kept).ok()) << "trial " << trial;
    }
  }
}

TEST(ShadowCalibrationTest, CoupledEntryWithLittleCrossTalkSplitsIntoTwoTables) {
  ShadowCalibrationFile file = LoadOrDie("coupled.yaml");
  ASSERT_THAT(file.coupled, SizeIs(1));
  EXPECT_EQ(file.coupled[0].line, 10);
  ASSERT_THAT(file.coupled[0].points, SizeIs(9));
  EXPECT_EQ(file.coupled[0].points[8].line, 18);
  EXPECT_TRUE(file.defects.empty()) << Messages(file.defects)[0];
  // THJ4's split table replaces its own, in place; THJ5 follows.
  ASSERT_THAT(file.tables, SizeIs(3));
  EXPECT_EQ(file.tables[0].joint, "FFJ3");
  EXPECT_EQ(file.tables[1].joint, "THJ4");
  EXPECT_EQ(file.tables[1].coupled_with, "THJ5");
  EXPECT_THAT(
      Pairs(file.tables[1].points),
      ElementsAre(std::pair(1600.0, 0.0), std::pair(1870.0, 22.5), std::pair(2140.0, 45.0)));
  EXPECT_EQ(file.tables[2].joint, "THJ5");
  EXPECT_THAT(
      Pairs(file.tables[2].points),
      ElementsAre(std::pair(3022.0, -60.0), std::pair(2001.0, 0.0), std::pair(980.0, 60.0)));
  const std::string f = "formats/testdata/shadow/coupled.yaml:";
  std::vector<std::string> warnings;
  for (const ShadowWarning& w : file.warnings) warnings.push_back(w.message);
  EXPECT_THAT(
      warnings,
      ElementsAre(
          absl::StrCat(f,
                       "7: THJ4: also in sr_calibrations_coupled (line 10); like Shadow's driver, "
                       "the coupled calibration is used and this table ignored"),
          absl::StrCat(f,
                       "10: THJ4: split from the coupled entry [THJ4, THJ5]: 9 rows -> 3 points "
                       "of THJ4's own raw -> angle (cross-talk at most 0.083 deg)"),
          absl::StrCat(f,
                       "10: THJ5: split from the coupled entry [THJ4, THJ5]: 9 rows -> 3 points "
                       "of THJ5's own raw -> angle (cross-talk at most 0.118 deg)")));
}

TEST(ShadowCalibrationTest, TrulyTwoDimensionalCoupledEntriesAreDefects) {
  ShadowCalibrationFile file = LoadOrDie("coupled_2d.yaml");
  EXPECT_THAT(
      Messages(file.defects),
      ElementsAre("formats/testdata/shadow/coupled_2d.yaml:8: THJ1: in the coupled entry [THJ1, "
                  "THJ2], at 0 deg its raw spans 1000..1160 as THJ2 moves: up to 3.6 deg of "
                  "cross-talk (tolerance 0.5 deg): the calibration is truly 2-D (Shadow's driver "
                  "reads both angles from both raws) and calib's one table per joint cannot "
                  "represent it"));
  EXPECT_EQ(file.defects[0].kind, ShadowDefect::kTwoDimensional);
  EXPECT_EQ(Find(file.tables, "THJ1"), nullptr);
  ASSERT_NE(Find(file.tables, "THJ2"), nullptr);
  EXPECT_THAT(Pairs(Find(file.tables, "THJ2")->points),
              ElementsAre(std::pair(1701.0, -40.0), std::pair(2100.0, 40.0)));

  // Shadow's own test data: each joint's angle is not even a function of
  // its raw value.
  ShadowCalibrationFile grid = ParseOrDie(
      "sr_calibrations_coupled: [\n"
      "  [[\"THJ1\", \"THJ2\"], [[[0.0, 0.0], 0.0, 0.0], [[0.0, 1.0], 0.5, 0.5],\n"
      "                      [[1.0, 1.0], 1.0, 1.0]]],\n"
      "]\n");
  ASSERT_THAT(grid.defects, SizeIs(2));
  EXPECT_THAT(grid.defects[0].message,
              HasSubstr("THJ1: in the coupled entry [THJ1, THJ2], the angle is not a monotonic "
                        "function of THJ1's own raw value (mean raw per jig angle, in raw order: "
                        "raw 0 -> 0 deg, 0 -> 0.5 deg, 1 -> 1 deg)"));
  EXPECT_TRUE(grid.tables.empty());

  // The GUI's one-row placeholder splits into one-row tables.
  ShadowCalibrationFile mock =
      ParseOrDie("sr_calibrations_coupled: [[[\"m1\", \"m2\"], [[[0.0, 0.0], 0.0, 0.0]]]]\n");
  ASSERT_THAT(mock.defects, SizeIs(2));
  EXPECT_EQ(mock.defects[0].kind, ShadowDefect::kTooFewPoints);
}

TEST(ShadowCalibrationTest, ImportReplacesTheFilesTablesAndKeepsTheRest) {
  const calib::v1::RobotConfig builtin = BuiltinConfig();
  calib::v1::RobotConfig config = builtin;
  absl::StatusOr<ShadowImportSummary> summary =
      ImportShadowCalibration(LoadOrDie("list_form.yaml"), {}, config);
  ASSERT_TRUE(summary.ok()) << summary.status();
  EXPECT_THAT(summary->imported, ElementsAre("WRJ2", "FFJ4", "FFJ3"));  // config order
  EXPECT_THAT(summary->kept_existing, SizeIs(builtin.sensors_size() - 3));
  EXPECT_TRUE(summary->repairs.empty());
  EXPECT_THAT(Pairs(Sensor(config, "FFJ4")),
              ElementsAre(std::pair(880.0, -20.0), std::pair(1090.0, -10.0), std::pair(1460.0, 0.0),
                          std::pair(1880.0, 10.0), std::pair(2140.0, 20.0)));
  EXPECT_EQ(Pairs(Sensor(config, "FFJ2")), Pairs(Sensor(builtin, "FFJ2")));
  EXPECT_EQ(Sensor(config, "FFJ4").kind(), Sensor(builtin, "FFJ4").kind());
  EXPECT_EQ(config.markers_size(), builtin.markers_size());
}

TEST(ShadowCalibrationTest, ImportListsEveryProblemAndChangesNothing) {
  const calib::v1::RobotConfig builtin = BuiltinConfig();
  calib::v1::RobotConfig config = builtin;
  absl::StatusOr<ShadowImportSummary> summary =
      ImportShadowCalibration(LoadOrDie("defective.yaml"), {}, config);
  ASSERT_EQ(summary.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(Msg(summary.status()),
              StartsWith("formats/testdata/shadow/defective.yaml: 7 problems; nothing imported:\n"
                         "  formats/testdata/shadow/defective.yaml:3: FFJ2: not monotonic"));
  EXPECT_THAT(Msg(summary.status()), HasSubstr("\n  formats/testdata/shadow/defective.yaml:10: "
                                               "WRJ1: has 1 row"));
  EXPECT_EQ(config.SerializeAsString(), builtin.SerializeAsString());

  // Repairing: only the unrepairable remain (flat FFJ1, one-row WRJ1).
  summary = ImportShadowCalibration(LoadOrDie("defective.yaml"), Options(true), config);
  ASSERT_EQ(summary.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(Msg(summary.status()), StartsWith("formats/testdata/shadow/defective.yaml: 2 "
                                                "problems; nothing imported:\n"));
  EXPECT_THAT(Msg(summary.status()), HasSubstr("FFJ1: flat table"));
  EXPECT_EQ(config.SerializeAsString(), builtin.SerializeAsString());

  // Skipping those two as well: everything else is repaired.
  summary =
      ImportShadowCalibration(LoadOrDie("defective.yaml"), Options(true, {"FFJ1", "WRJ1"}), config);
  ASSERT_TRUE(summary.ok()) << summary.status();
  EXPECT_THAT(summary->skipped, ElementsAre("FFJ1", "WRJ1"));
  std::vector<std::string> repaired;
  for (const ShadowRepair& r : summary->repairs) repaired.push_back(r.joint);
  EXPECT_THAT(repaired, ElementsAre("FFJ2", "MFJ3", "THJ2", "RFJ3", "LFJ5"));
  EXPECT_THAT(
      Pairs(Sensor(config, "LFJ5")),
      ElementsAre(std::pair(1084.0, 0.0), std::pair(1668.0, 22.5), std::pair(2105.0, 45.0)));
  EXPECT_EQ(Pairs(Sensor(config, "WRJ1")), Pairs(Sensor(builtin, "WRJ1")));
}

TEST(ShadowCalibrationTest, ImportRefusesUnknownJointsUnlessSkipped) {
  calib::v1::RobotConfig config = BuiltinConfig();
  const ShadowCalibrationFile file = LoadOrDie("repairable.yaml");
  absl::StatusOr<ShadowImportSummary> summary =
      ImportShadowCalibration(file, Options(true), config);
  ASSERT_EQ(summary.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(Msg(summary.status()),
              HasSubstr("repairable.yaml: the robot has no sensor for XXJ9 (line 9)"));

  summary = ImportShadowCalibration(file, Options(false, {"XXJ9", "YYJ1"}), config);
  ASSERT_EQ(summary.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(Msg(summary.status()),
              HasSubstr("repairable.yaml: asked to skip YYJ1, which the file does not calibrate"));

  summary = ImportShadowCalibration(file, Options(true, {"XXJ9"}), config);
  ASSERT_TRUE(summary.ok()) << summary.status();
  EXPECT_THAT(summary->imported, ElementsAre("FFJ3", "FFJ2", "MFJ3"));
  EXPECT_THAT(summary->skipped, ElementsAre("XXJ9"));
  ASSERT_THAT(summary->repairs, SizeIs(2));
  EXPECT_THAT(Pairs(summary->repairs[0].dropped), ElementsAre(std::pair(1162.0, 0.0)));
  EXPECT_THAT(Pairs(summary->repairs[1].dropped), ElementsAre(std::pair(1937.99, 22.5)));
  EXPECT_EQ(Sensor(config, "MFJ3").manual_calibration_size(), 5);
}

TEST(ShadowCalibrationTest, ImportMatchesPrefixedJointNames) {
  calib::v1::RobotConfig config = BuiltinConfig();
  for (calib::v1::JointSensor& s : *config.mutable_sensors())
    s.set_joint(absl::StrCat("rh_", s.joint()));
  const ShadowCalibrationFile file = LoadOrDie("list_form.yaml");
  absl::StatusOr<ShadowImportSummary> summary = ImportShadowCalibration(file, {}, config);
  ASSERT_EQ(summary.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(Msg(summary.status()),
              HasSubstr("the robot has no sensor for FFJ3 (line 4), FFJ4 (line 5), WRJ2 (line 10) "
                        "(its sensors: rh_WRJ2, rh_WRJ1,"));
  EXPECT_THAT(Msg(summary.status()),
              HasSubstr("; the robot has rh_FFJ3 for the file's FFJ3: a joint-name prefix "
                        "(\"rh_\")?"));
  summary = ImportShadowCalibration(file, Options(false, {}, "rh_"), config);
  ASSERT_TRUE(summary.ok()) << summary.status();
  EXPECT_THAT(summary->imported, ElementsAre("rh_WRJ2", "rh_FFJ4", "rh_FFJ3"));
}

TEST(ShadowCalibrationTest, ImportOfCoupledAndTwoDimensionalEntries) {
  calib::v1::RobotConfig config = BuiltinConfig();
  absl::StatusOr<ShadowImportSummary> summary =
      ImportShadowCalibration(LoadOrDie("coupled.yaml"), {}, config);
  ASSERT_TRUE(summary.ok()) << summary.status();
  EXPECT_THAT(summary->imported, ElementsAre("FFJ3", "THJ5", "THJ4"));
  EXPECT_THAT(summary->warnings, SizeIs(3));
  EXPECT_THAT(
      Pairs(Sensor(config, "THJ5")),
      ElementsAre(std::pair(3022.0, -60.0), std::pair(2001.0, 0.0), std::pair(980.0, 60.0)));

  const ShadowCalibrationFile two_d = LoadOrDie("coupled_2d.yaml");
  summary = ImportShadowCalibration(two_d, Options(true), config);
  ASSERT_EQ(summary.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(Msg(summary.status()), HasSubstr("1 problem; nothing imported:\n  "));
  EXPECT_THAT(Msg(summary.status()), HasSubstr("THJ1: in the coupled entry [THJ1, THJ2]"));
  summary = ImportShadowCalibration(two_d, Options(false, {"THJ1"}), config);
  ASSERT_TRUE(summary.ok()) << summary.status();
  EXPECT_THAT(summary->imported, ElementsAre("FFJ3", "THJ2"));
  EXPECT_THAT(summary->skipped, ElementsAre("THJ1"));
}

TEST(ShadowCalibrationTest, ImportRefusesARepairThatLeavesOneRow) {
  calib::v1::RobotConfig config = BuiltinConfig();
  absl::StatusOr<ShadowImportSummary> summary = ImportShadowCalibration(
      ParseOrDie("sr_calibrations: [[FFJ3, [[1000, 0], [1000, 10]]]]\n"), Options(true), config);
  ASSERT_EQ(summary.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(Msg(summary.status()),
              HasSubstr("c.yaml:1: FFJ3: a repair would keep only 1 row; need at least 2"));
}

// docs/export.md's example, rows spelled out.
constexpr char kExportedYaml[] =
    "# Shadow Hand joint calibration (sr_calibrations), written by calib (docs/export.md).\n"
    "# robot: robots/hand-1 (Hand one)\n"
    "# calibration: robots/hand-1/calibrations/c1\n"
    "# created: by calibd 0.1.0 at 2024-05-01T12:00:00Z\n"
    "# Fitted joints: interpolation within 0.05 deg of the fitted curve over each table's raw "
    "range.\n"
    "# Largest table 3 points, largest error left 0.049841 deg.\n"
    "#   FFJ3: fitted affine, 2 points over raw 660..3480, max error 0.000000 deg\n"
    "#   FFJ4: fitted rational, 3 points over raw 1200..3000, max error 0.049841 deg\n"
    "#   LFJ5: manual (status \"unobserved\"), 3 points\n"
    "sr_calibrations: [\n"
    "[\"FFJ3\", [[3480.0, 0.0], [660.0, 90.0]]],\n"
    "[\"FFJ4\", [[1200.0, -20.158275], [1212.0, -19.570929], [1277.0, -16.588679]]],\n"
    "[\"LFJ5\", [[1000.5, 0.0], [1800.0, 22.5], [2500.25, 45.0]]],\n"
    "]\n";

TEST(ShadowCalibrationTest, ReadsTheDocumentedExportFormat) {
  ShadowCalibrationFile file = ParseOrDie(kExportedYaml);
  EXPECT_TRUE(file.defects.empty());
  EXPECT_TRUE(file.warnings.empty());
  ASSERT_THAT(file.tables, SizeIs(3));
  EXPECT_EQ(file.tables[1].line, 12);
  EXPECT_EQ(file.tables[1].points[0].angle_deg, -20.158275);
}

TEST(ShadowCalibrationTest, OurOwnExportImportsCleanly) {
  v1::Robot robot;
  robot.set_name("robots/hand-1");
  *robot.mutable_config() = BuiltinConfig();
  v1::CalibrationResult result;
  result.set_name("robots/hand-1/calibrations/c1");
  v1::JointResult* ffj3 = result.add_joints();
  ffj3->set_joint("FFJ3");
  ffj3->set_kind(v1::POTENTIOMETER);
  ffj3->set_joint_status(v1::JOINT_OK);
  constexpr double kRad = M_PI / 180;
  ffj3->mutable_affine()->set_slope_rad_per_count(-90.0 / 2817 * kRad);
  ffj3->mutable_affine()->set_offset_rad(3477 * 90.0 / 2817 * kRad);
  ffj3->set_correction_gain(1);
  v1::JointResult* lfj5 = result.add_joints();
  lfj5->set_joint("LFJ5");
  lfj5->set_kind(v1::POTENTIOMETER);
  lfj5->set_joint_status(v1::JOINT_UNOBSERVED);
  lfj5->set_correction_gain(1);
  absl::StatusOr<server::ShadowYamlExport> exported = server::ExportShadowYaml(result, robot, 0.05);
  ASSERT_TRUE(exported.ok()) << exported.status();

  ShadowCalibrationFile file = ParseOrDie(exported->yaml);
  EXPECT_THAT(Messages(file.defects), ElementsAre());
  EXPECT_TRUE(file.warnings.empty());
  ASSERT_EQ(file.tables.size(), exported->joints.size());  // every config sensor
  calib::v1::RobotConfig config = robot.config();
  absl::StatusOr<ShadowImportSummary> summary = ImportShadowCalibration(file, {}, config);
  ASSERT_TRUE(summary.ok()) << summary.status();
  EXPECT_TRUE(summary->kept_existing.empty());
  // Exact doubles back, row for row.
  for (const server::ShadowJointTable& t : exported->joints) {
    std::vector<std::pair<double, double>> rows;
    for (const CalibrationPoint& p : t.points) rows.emplace_back(p.raw, p.angle_deg);
    EXPECT_EQ(Pairs(Sensor(config, t.joint)), rows) << t.joint;
  }
  // Joints kept manual come back as they were.
  EXPECT_EQ(Pairs(Sensor(config, "LFJ5")), Pairs(Sensor(robot.config(), "LFJ5")));
}

}  // namespace
}  // namespace calib::formats
