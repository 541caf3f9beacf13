// `calibctl robot create --manual-calibration calibration.yaml` as a user
// runs it: the real binary ($CALIBCTL) against a real calibd ($CALIBD) on
// loopback with a temporary SQLite database.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "tests/calibctl_fixture.h"
#include "tests/test_data.h"

namespace calib::client {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::Not;
using ::testing::SizeIs;
using ::testing::StartsWith;

// Test files, relative to the repository root (the tests' working dir).
constexpr char kData[] = "formats/testdata/shadow/";

using calib::testing::CommandRun;

// [[raw, angle_deg], ...] of one sensor in `robot show --json` output.
std::vector<std::pair<double, double>> Table(const nlohmann::json& robot,
                                             const std::string& joint) {
  std::vector<std::pair<double, double>> rows;
  for (const nlohmann::json& sensor : robot["config"]["sensors"]) {
    if (sensor["joint"] != joint) continue;
    for (const nlohmann::json& p : sensor["manual_calibration"]) {
      rows.emplace_back(p["raw"].get<double>(), p["angle_deg"].get<double>());
    }
  }
  return rows;
}

std::vector<std::pair<double, double>> Table(const v1::RobotConfig& config,
                                             const std::string& joint) {
  std::vector<std::pair<double, double>> rows;
  for (const v1::JointSensor& sensor : config.sensors()) {
    if (sensor.joint() != joint) continue;
    for (const v1::CalibrationPoint& p : sensor.manual_calibration()) {
      rows.emplace_back(p.raw(), p.angle_deg());
    }
  }
  return rows;
}

class RobotImportTest : public calib::testing::CalibctlFixture {
 protected:
  nlohmann::json ShowJson(const std::string& robot) {
    CommandRun run = Admin({"--json", "robot", "show", robot});
    EXPECT_EQ(run.exit_code, 0) << run.err;
    return nlohmann::json::parse(run.out, nullptr, false);
  }
};

TEST_F(RobotImportTest, BuiltinRobotGetsTheFilesTablesAndKeepsTheRest) {
  CommandRun run = Admin({"robot", "create", "hand-1", "--builtin", "shadow_hand",
                          "--manual-calibration", std::string(kData) + "list_form.yaml"});
  ASSERT_EQ(run.exit_code, 0) << run.err;
  EXPECT_THAT(run.out, StartsWith("manual calibration from formats/testdata/shadow/list_form.yaml:\n"
                                  "  imported (3): WRJ2 FFJ4 FFJ3\n"
                                  "  kept the config's table (21): WRJ1 FFJ2 FFJ1 "));
  EXPECT_THAT(run.out, HasSubstr("\ncreated robots/hand-1 (24 joints, 24 sensors, "));
  EXPECT_EQ(run.err, "");

  const nlohmann::json robot = ShowJson("hand-1");
  EXPECT_EQ(robot["builtin_model"], "shadow_hand");
  EXPECT_THAT(Table(robot, "FFJ4"),
              ElementsAre(std::pair(880.0, -20.0), std::pair(1090.0, -10.0), std::pair(1460.0, 0.0),
                          std::pair(1880.0, 10.0), std::pair(2140.0, 20.0)));
  EXPECT_THAT(Table(robot, "WRJ2"), SizeIs(4));
  // The rest of the built-in config arrived intact.
  const v1::RobotConfig builtin = calib::testing::BuiltinConfig();
  EXPECT_EQ(Table(robot, "FFJ2"), Table(builtin, "FFJ2"));
  EXPECT_THAT(robot["config"]["markers"], SizeIs(builtin.markers_size()));
}

TEST_F(RobotImportTest, DefectiveFileCreatesNothingUntilRepaired) {
  const std::string file = std::string(kData) + "repairable.yaml";
  CommandRun run = Admin(
      {"robot", "create", "hand-2", "--builtin", "shadow_hand", "--manual-calibration", file});
  EXPECT_EQ(run.exit_code, 13);
  EXPECT_EQ(run.out, "");
  EXPECT_THAT(run.err, StartsWith("calibctl: INVALID_ARGUMENT: formats/testdata/shadow/"
                                  "repairable.yaml: 3 problems; nothing imported:\n"));
  EXPECT_THAT(run.err, HasSubstr("\n  formats/testdata/shadow/repairable.yaml:5: FFJ2: not "
                                 "monotonic: raw 1162 -> 0 deg, 1316.06 -> 90 deg, 1737.96 -> "
                                 "67.5 deg, 2163.96 -> 45 deg, 2612.7 -> 22.5 deg (in raw order; "
                                 "the angle rises then falls)\n"));
  EXPECT_THAT(run.err, HasSubstr("repairable.yaml:6: MFJ3: not strictly monotonic: the angle "
                                 "stays at 22.5 deg from raw 1927.85 to raw 1937.99\n"));
  EXPECT_THAT(run.err, HasSubstr("repairable.yaml: the robot has no sensor for XXJ9 (line 9)\n"));
  EXPECT_THAT(run.err, HasSubstr("\n  --repair-tables drops the fewest rows"));
  EXPECT_THAT(run.err, HasSubstr("\n  --skip-joints FFJ2,MFJ3,XXJ9 leaves those joints out: "
                                 "the robot keeps its existing table for them"));
  // Nothing reached the server.
  run = Admin({"robot", "show", "hand-2"});
  EXPECT_EQ(run.exit_code, 15);
  EXPECT_THAT(run.err, StartsWith("calibctl: NOT_FOUND: "));

  // Repairing fixes the tables; the unknown joint still needs skipping.
  run = Admin({"robot", "create", "hand-2", "--builtin", "shadow_hand", "--manual-calibration",
               file, "--repair-tables"});
  EXPECT_EQ(run.exit_code, 13);
  EXPECT_THAT(run.err, HasSubstr("1 problem; nothing imported:\n  formats/testdata/shadow/"
                                 "repairable.yaml: the robot has no sensor for XXJ9 (line 9)"));
  EXPECT_THAT(run.err, Not(HasSubstr("--repair-tables")));
  EXPECT_THAT(run.err, HasSubstr("\n  --skip-joints XXJ9 leaves that joint out"));

  run = Admin({"robot", "create", "hand-2", "--builtin", "shadow_hand", "--manual-calibration",
               file, "--repair-tables", "--skip-joints", "XXJ9"});
  ASSERT_EQ(run.exit_code, 0) << run.err;
  EXPECT_THAT(run.out, HasSubstr("  imported (3): FFJ3 FFJ2 MFJ3\n"));
  EXPECT_THAT(run.out, HasSubstr("  skipped as asked (1): XXJ9\n"));
  EXPECT_THAT(run.out,
              HasSubstr("  repaired FFJ2 (line 5): dropped 1 of 5 rows: raw 1162 -> 0 deg; kept "
                        "4: raw 2612.7 -> 22.5 deg, 2163.96 -> 45 deg, 1737.96 -> 67.5 deg, "
                        "1316.06 -> 90 deg\n"));
  EXPECT_THAT(run.out, HasSubstr("  repaired MFJ3 (line 6): dropped 1 of 6 rows: raw 1937.99 -> "
                                 "22.5 deg; kept 5: "));
  const nlohmann::json robot = ShowJson("hand-2");
  EXPECT_THAT(Table(robot, "FFJ2"),
              ElementsAre(std::pair(2612.7, 22.5), std::pair(2163.96, 45.0),
                          std::pair(1737.96, 67.5), std::pair(1316.06, 90.0)));
  EXPECT_THAT(Table(robot, "MFJ3"), SizeIs(5));
}

TEST_F(RobotImportTest, JsonSummaryOfARealWorldFile) {
  // Modelled on shadow-robot/sr-config's rh calibration.yaml (dict form):
  // the four J2 tables have a stale 0 deg row.
  CommandRun run =
      Admin({"--json", "robot", "create", "hand-3", "--builtin", "shadow_hand",
             "--manual-calibration", std::string(kData) + "sr_config_rh.yaml", "--repair-tables"});
  ASSERT_EQ(run.exit_code, 0) << run.err;
  const nlohmann::json out = nlohmann::json::parse(run.out, nullptr, false);
  ASSERT_TRUE(out.is_object()) << run.out;
  EXPECT_EQ(out["robot"]["name"], "robots/hand-3");
  const nlohmann::json& summary = out["manual_calibration_import"];
  EXPECT_EQ(summary["file"], "formats/testdata/shadow/sr_config_rh.yaml");
  EXPECT_THAT(summary["imported"], SizeIs(24));
  EXPECT_THAT(summary["kept_existing"], SizeIs(0));
  EXPECT_THAT(summary["warnings"], SizeIs(0));
  ASSERT_THAT(summary["repairs"], SizeIs(4));
  std::vector<std::string> repaired;
  for (const nlohmann::json& r : summary["repairs"]) {
    repaired.push_back(r["joint"]);
    ASSERT_THAT(r["dropped"], SizeIs(1));
    EXPECT_EQ(r["dropped"][0]["angle_deg"], 0.0);
    EXPECT_THAT(r["kept"], SizeIs(4));
  }
  EXPECT_THAT(repaired, ElementsAre("FFJ2", "MFJ2", "RFJ2", "LFJ2"));
  EXPECT_EQ(summary["repairs"][0]["dropped"][0]["raw"], 1155.17);
  EXPECT_EQ(summary["repairs"][0]["line"], 3);
  // The printed robot is what the server stored.
  EXPECT_EQ(Table(out["robot"], "FFJ2"), Table(ShowJson("hand-3"), "FFJ2"));
  EXPECT_THAT(Table(out["robot"], "FFJ2"), SizeIs(4));
}

TEST_F(RobotImportTest, MjcfWithConfigAndCoupledEntries) {
  const std::string file = std::string(kData) + "coupled.yaml";
  CommandRun run = Admin({"robot", "create", "hand-4", "--mjcf", "models/shadow_hand/hand.xml",
                          "--manual-calibration", file});
  EXPECT_EQ(run.exit_code, 13);
  EXPECT_THAT(run.err, HasSubstr("--manual-calibration with --mjcf needs --config"));

  run = Admin({"robot", "create", "hand-4", "--mjcf", "models/shadow_hand/hand.xml", "--config",
               "models/shadow_hand/robot.json", "--manual-calibration", file});
  ASSERT_EQ(run.exit_code, 0) << run.err;
  EXPECT_THAT(run.err, HasSubstr("calibctl: warning: formats/testdata/shadow/coupled.yaml:10: "
                                 "THJ5: split from the coupled entry [THJ4, THJ5]"));
  EXPECT_THAT(run.out, HasSubstr("  imported (3): FFJ3 THJ5 THJ4\n"));
  const nlohmann::json robot = ShowJson("hand-4");
  EXPECT_THAT(Table(robot, "THJ5"), ElementsAre(std::pair(3022.0, -60.0), std::pair(2001.0, 0.0),
                                                std::pair(980.0, 60.0)));
}

TEST_F(RobotImportTest, FlagsNeedTheFileAndHelpShowsAnExample) {
  CommandRun run =
      Admin({"robot", "create", "hand-5", "--builtin", "shadow_hand", "--repair-tables"});
  EXPECT_EQ(run.exit_code, 2);
  run = Admin({"robot", "create", "--help"});
  EXPECT_EQ(run.exit_code, 0);
  EXPECT_THAT(run.out, HasSubstr("--manual-calibration calibration.yaml"));
  EXPECT_THAT(run.out, HasSubstr("--repair-tables"));
}

}  // namespace
}  // namespace calib::client
