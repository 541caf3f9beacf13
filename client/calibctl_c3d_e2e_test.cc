// calibctl upload --mocap file.c3d as a user runs it: the real binary
// ($CALIBCTL) against a real calibd ($CALIBD) on loopback, with the sample
// C3D files of tests/data/c3d mapped to the built-in hand's markers.

#include <gmock/gmock.h>
#include <google/protobuf/util/json_util.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "tests/calibctl_fixture.h"
#include "tests/test_data.h"

namespace calib::client {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;
using ::testing::StartsWith;

const char kSampleDir[] = "tests/data/c3d";

using calib::testing::CommandRun;
std::string ReadAll(const std::string& path) { return calib::testing::ReadWholeFile(path); }

class CalibctlC3dTest : public calib::testing::CalibctlFixture {
 protected:
  void SetUp() override {
    // Part of the repository: missing files fail the test, never skip it.
    ASSERT_TRUE(std::filesystem::exists(kSampleDir)) << kSampleDir << " is missing from the tree";
    CalibctlFixture::SetUp();
  }

  // Creates `robot` from the built-in hand with a config whose markers map to
  // C3D points: by label (markers 0 and 1: "RFT1", "rft2") or by index
  // (the rest: points 4..26, so point 3 is left over) when `by_label`;
  // else every marker k by index k + 1.
  void CreateRobot(const std::string& robot, bool by_label) {
    calib::v1::RobotConfig config = calib::testing::BuiltinConfig();
    ASSERT_EQ(config.markers_size(), 25);
    for (int k = 0; k < config.markers_size(); ++k) {
      calib::v1::Marker* marker = config.mutable_markers(k);
      if (!by_label) {
        marker->set_mocap_index(k + 1);
      } else if (k < 2) {
        marker->set_mocap_label(k == 0 ? "RFT1" : "rft2");
      } else {
        marker->set_mocap_index(k + 2);
      }
    }
    std::string json;
    ASSERT_TRUE(google::protobuf::util::MessageToJsonString(config, &json).ok());
    const std::string path = dir_ + "/" + robot + ".json";
    std::ofstream(path) << json;
    CommandRun run =
        Admin({"robot", "create", robot, "--builtin", "shadow_hand", "--config", path});
    ASSERT_EQ(run.exit_code, 0) << run.err;
  }

  void CreateSession(const std::string& robot, const std::string& session) {
    CommandRun run = Admin({"session", "create", robot, session, "--kind", "tracking"});
    ASSERT_EQ(run.exit_code, 0) << run.err;
  }

  nlohmann::json SessionStats(const std::string& session) {
    CommandRun run = Admin({"--json", "session", "show", session});
    EXPECT_EQ(run.exit_code, 0) << run.err;
    return nlohmann::json::parse(run.out)["stats"];
  }

  std::string Sample(const std::string& name) const { return std::string(kSampleDir) + "/" + name; }
};

TEST_F(CalibctlC3dTest, UploadsTheSampleAndTheDecVariantIdentically) {
  CreateRobot("hand-1", /*by_label=*/true);
  CreateSession("hand-1", "pc");
  CreateSession("hand-1", "dec");

  CommandRun run = Admin({"upload", "hand-1/pc", "--mocap", Sample("Eb015pr.c3d")});
  ASSERT_EQ(run.exit_code, 0) << run.out << run.err;
  EXPECT_THAT(run.out, HasSubstr(": C3D Intel float, 450 frames at 50 Hz from frame 1 (0.000 .. "
                                 "8.980 s), 26 points, units mm, 16 analog channels"));
  EXPECT_THAT(run.out, HasSubstr("mapped 25 markers to C3D points (1 of the file's 26 points not "
                                 "used)"));
  EXPECT_THAT(run.out, HasSubstr("mocap_label (ignoring case)"));  // "rft2" -> RFT2
  EXPECT_THAT(run.out, HasSubstr("committed 450 mocap frames"));
  EXPECT_THAT(run.out, Not(HasSubstr("warning")));

  nlohmann::json stats = SessionStats("hand-1/pc");
  EXPECT_EQ(stats["mocap"]["count"], "450");
  EXPECT_DOUBLE_EQ(stats["mocap"]["first_timestamp_s"].get<double>(), 0);
  EXPECT_NEAR(stats["mocap"]["last_timestamp_s"].get<double>(), 449.0 / 50, 1e-9);
  EXPECT_NEAR(stats["mocap"]["effective_rate_hz"].get<double>(), 50, 1e-6);
  ASSERT_EQ(stats["markers"].size(), 25u);

  // The DEC file (VAX floats) with --json: the same frames, byte for byte.
  run = Admin({"--json", "upload", "hand-1/dec", "--mocap", Sample("Eb015vr.c3d")});
  ASSERT_EQ(run.exit_code, 0) << run.err;
  nlohmann::json result = nlohmann::json::parse(run.out);
  EXPECT_EQ(result["committed_mocap_frames"], 450);
  EXPECT_EQ(result["mocap_file"]["processor"], "DEC");
  EXPECT_EQ(result["mocap_file"]["frames"], 450);
  EXPECT_EQ(result["mocap_file"]["rate_hz"], 50.0);
  EXPECT_EQ(result["mocap_file"]["unmapped_points"], 1);
  ASSERT_EQ(result["mocap_file"]["markers"].size(), 25u);
  EXPECT_EQ(result["mocap_file"]["markers"][0]["label"], "RFT1");
  EXPECT_EQ(result["mocap_file"]["markers"][2]["point"], 4);
  EXPECT_EQ(result["mocap_file"]["markers"][2]["by"], "mocap_index");
  const std::string pc_csv = dir_ + "/pc.csv", dec_csv = dir_ + "/dec.csv";
  ASSERT_EQ(Admin({"download", "hand-1/pc", "--mocap", pc_csv}).exit_code, 0);
  ASSERT_EQ(Admin({"download", "hand-1/dec", "--mocap", dec_csv}).exit_code, 0);
  EXPECT_EQ(ReadAll(pc_csv), ReadAll(dec_csv));
  EXPECT_GT(ReadAll(pc_csv).size(), 100000u);

  // The format by flag, whatever the extension.
  const std::string renamed = dir_ + "/recording.dat";
  std::filesystem::copy_file(Sample("Eb015pi.c3d"), renamed);
  CreateSession("hand-1", "int");
  run = Admin({"upload", "hand-1/int", "--mocap", renamed, "--mocap-format", "c3d"});
  ASSERT_EQ(run.exit_code, 0) << run.err;
  EXPECT_THAT(run.out, HasSubstr("C3D Intel int, 450 frames"));
  // Units come from the file.
  run = Admin({"upload", "hand-1/int", "--mocap", Sample("Eb015pi.c3d"), "--mocap-units", "m"});
  EXPECT_EQ(run.exit_code, 13);
  EXPECT_THAT(run.err, HasSubstr("--mocap-units applies to CSV files"));
}

TEST_F(CalibctlC3dTest, BadFilesFailClearlyAndUploadNothing) {
  CreateRobot("hand-1", /*by_label=*/true);
  CreateSession("hand-1", "s1");

  // Truncated in the data section.
  const std::string truncated = dir_ + "/truncated.c3d";
  std::ofstream(truncated, std::ios::binary) << ReadAll(Sample("Eb015pr.c3d")).substr(0, 100000);
  CommandRun run = Admin({"upload", "hand-1/s1", "--mocap", truncated});
  EXPECT_EQ(run.exit_code, 13);
  EXPECT_THAT(run.err, StartsWith("calibctl: INVALID_ARGUMENT: " + truncated +
                                  ": byte 5120: "
                                  "the data section is truncated: 450 frames of 672 bytes"));

  // Not a C3D file at all.
  const std::string text = dir_ + "/notes.c3d";
  std::ofstream(text) << std::string(600, 'x');
  run = Admin({"upload", "hand-1/s1", "--mocap", text});
  EXPECT_EQ(run.exit_code, 13);
  EXPECT_THAT(run.err, HasSubstr("not a C3D file: header byte 2 is 0x78, expected 0x50"));

  // The corrupted parameter section reads (with a warning), but its labels
  // (P1..P45) are not the ones the markers name: every missing marker listed.
  run = Admin({"upload", "hand-1/s1", "--mocap", Sample("bad_parameter_section.c3d")});
  EXPECT_EQ(run.exit_code, 13);
  EXPECT_THAT(run.out, HasSubstr("warning: byte 5564: corrupt parameter record"));
  EXPECT_THAT(run.err, HasSubstr("no point for 2 of the robot's 25 markers: "));
  EXPECT_THAT(run.err, HasSubstr("(mocap_label 'RFT1': no point has this label)"));
  EXPECT_THAT(run.err, HasSubstr("--allow-missing-markers"));

  nlohmann::json stats = SessionStats("hand-1/s1");
  EXPECT_EQ(stats["mocap"]["count"], "0");
  EXPECT_EQ(stats["batches"], "0");

  // Allowed: the other 23 markers go up.
  run = Admin({"upload", "hand-1/s1", "--mocap", Sample("bad_parameter_section.c3d"),
               "--allow-missing-markers"});
  ASSERT_EQ(run.exit_code, 0) << run.err;
  EXPECT_THAT(run.out, HasSubstr("2 markers not in the file, not uploaded: "));
  EXPECT_EQ(SessionStats("hand-1/s1")["mocap"]["count"], "332");
}

// The corrupt parameter section recovers: mapped by point number, every
// marker is found and all 332 frames at 120 Hz go up.
TEST_F(CalibctlC3dTest, CorruptParameterSectionMappedByIndex) {
  CreateRobot("hand-2", /*by_label=*/false);
  CreateSession("hand-2", "s1");
  CommandRun run =
      Admin({"upload", "hand-2/s1", "--mocap", Sample("bad_parameter_section.c3d"), "--seal"});
  ASSERT_EQ(run.exit_code, 0) << run.err;
  EXPECT_THAT(run.out, HasSubstr("332 frames at 120 Hz"));
  EXPECT_THAT(run.out, HasSubstr("mapped 25 markers to C3D points (20 of the file's 45 points "
                                 "not used)"));
  nlohmann::json stats = SessionStats("hand-2/s1");
  EXPECT_EQ(stats["mocap"]["count"], "332");
  EXPECT_NEAR(stats["mocap"]["effective_rate_hz"].get<double>(), 120, 1e-6);

  // No parameters at all (PhaseSpace): by index only, units assumed mm.
  CreateSession("hand-2", "ps");
  run = Admin({"upload", "hand-2/ps", "--mocap", Sample("phasespace_sample.c3d")});
  ASSERT_EQ(run.exit_code, 0) << run.err;
  EXPECT_THAT(run.out, HasSubstr("701 frames at 30 Hz from frame 1 (0.000 .. 23.333 s), 40 points "
                                 "(unlabelled), units mm (assumed)"));
  EXPECT_THAT(run.out,
              HasSubstr("warning: no parameter section: labels unknown, units assumed mm"));
  EXPECT_EQ(SessionStats("hand-2/ps")["mocap"]["count"], "701");

  run = Admin({"upload", "--help"});
  EXPECT_EQ(run.exit_code, 0);
  EXPECT_THAT(run.out, HasSubstr("calibctl upload hand-1/s1 --mocap walk.c3d"));
  EXPECT_THAT(run.out, HasSubstr("--allow-missing-markers"));
}

}  // namespace
}  // namespace calib::client
