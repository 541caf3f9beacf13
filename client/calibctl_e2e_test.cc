// calibctl as a user runs it: the real binary ($CALIBCTL) against a real
// calibd ($CALIBD) on loopback, checking output, files and exit statuses.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "formats/batching.h"
#include "formats/csv.h"
#include "tests/calibctl_fixture.h"
#include "tests/test_data.h"

namespace calib::client {
namespace {

using ::testing::HasSubstr;
using ::testing::StartsWith;

using calib::testing::CommandRun;
std::string ReadAll(const std::string& path) { return calib::testing::ReadWholeFile(path); }

class CalibctlTest : public calib::testing::CalibctlFixture {
 protected:
  // Writes a mocap and a sensor CSV of `batches` seconds of synthetic data
  // for the built-in robot; returns the tables as written.
  void WriteSessionFiles(int batches) {
    const calib::v1::RobotConfig config = calib::testing::BuiltinConfig();
    formats::SampleCollector collector;
    for (int seq = 0; seq < batches; ++seq) {
      calib::testing::BatchSpec spec;
      spec.seq = seq;
      ASSERT_TRUE(collector.Add(calib::testing::MakeBatch(config, spec)).ok());
    }
    mocap_ = collector.TakeMocap();
    sensors_ = collector.TakeSensors();
    mocap_path_ = dir_ + "/mocap.csv";
    sensors_path_ = dir_ + "/sensors.csv";
    ASSERT_TRUE(formats::WriteMocapCsv(mocap_, formats::LengthUnit::kMillimetre, mocap_path_).ok());
    ASSERT_TRUE(formats::WriteSensorCsv(sensors_, sensors_path_).ok());
  }

  formats::MocapTable mocap_;
  formats::SensorTable sensors_;
  std::string mocap_path_, sensors_path_;
};

TEST_F(CalibctlTest, HealthNeedsNoToken) {
  CommandRun run = Calibctl({"--server", server_, "health"});
  EXPECT_EQ(run.exit_code, 0) << run.err;
  EXPECT_EQ(run.out, "SERVING\n");

  // A token file that does not exist does not matter to health.
  run = Calibctl({"--server", server_, "--token-file", dir_ + "/missing", "health"});
  EXPECT_EQ(run.exit_code, 0) << run.err;
}

TEST_F(CalibctlTest, HealthFailsWithOneWhenNothingServes) {
  calibd_->Kill();
  CommandRun run = Calibctl({"--server", server_, "--timeout", "2", "health"});
  EXPECT_EQ(run.exit_code, 1);
  EXPECT_THAT(run.err, StartsWith("calibctl: UNAVAILABLE: "));
}

TEST_F(CalibctlTest, UploadShowDownloadRoundTrip) {
  WriteSessionFiles(5);
  ASSERT_EQ(Admin({"robot", "create", "hand-1", "--builtin", "shadow_hand"}).exit_code, 0);
  CommandRun run = Admin({"session", "create", "hand-1", "s1", "--kind", "tracking"});
  ASSERT_EQ(run.exit_code, 0) << run.err;
  EXPECT_EQ(run.out, "created robots/hand-1/sessions/s1 (tracking)\n");

  // Not a terminal: plain lines, and the summary.
  run = Admin({"upload", "hand-1/s1", "--mocap", mocap_path_, "--sensors", sensors_path_,
               "--batch-frames", "1000"});
  ASSERT_EQ(run.exit_code, 0) << run.err;
  EXPECT_THAT(run.out, HasSubstr("3 batches acknowledged (0 duplicates)"));
  EXPECT_THAT(run.out, HasSubstr("committed 2400 mocap frames, 5000 sensor samples"));
  EXPECT_THAT(run.out, HasSubstr("upload: 100% (3/3 batches)"));

  run = Admin({"--json", "session", "show", "robots/hand-1/sessions/s1"});
  ASSERT_EQ(run.exit_code, 0) << run.err;
  nlohmann::json session = nlohmann::json::parse(run.out);
  EXPECT_EQ(session["stats"]["batches"], "3");
  EXPECT_EQ(session["stats"]["mocap"]["count"], "2400");
  EXPECT_EQ(session["stats"]["sensors"]["count"], "5000");
  EXPECT_EQ(session["state"], "OPEN");

  run = Admin({"session", "show", "hand-1/s1"});
  ASSERT_EQ(run.exit_code, 0) << run.err;
  EXPECT_THAT(run.out, HasSubstr("mocap:       2400 frames"));
  EXPECT_THAT(run.out, HasSubstr("marker visibility:"));
  EXPECT_THAT(run.out, HasSubstr("joint raw ranges:"));

  // Download: the same values, exactly.
  const std::string mocap_out = dir_ + "/mocap-out.csv", sensors_out = dir_ + "/sensors-out.csv";
  run = Admin({"download", "hand-1/s1", "--mocap", mocap_out, "--sensors", sensors_out});
  ASSERT_EQ(run.exit_code, 0) << run.err;
  EXPECT_EQ(ReadAll(mocap_out), ReadAll(mocap_path_));
  EXPECT_EQ(ReadAll(sensors_out), ReadAll(sensors_path_));

  // Again: everything is a duplicate. With --resume: only the check batch.
  run = Admin({"upload", "hand-1/s1", "--mocap", mocap_path_, "--sensors", sensors_path_,
               "--batch-frames", "1000"});
  ASSERT_EQ(run.exit_code, 0) << run.err;
  EXPECT_THAT(run.out, HasSubstr("3 batches acknowledged (3 duplicates)"));
  run = Admin({"--json", "upload", "hand-1/s1", "--mocap", mocap_path_, "--sensors", sensors_path_,
               "--batch-frames", "1000", "--resume", "--seal"});
  ASSERT_EQ(run.exit_code, 0) << run.err;
  nlohmann::json result = nlohmann::json::parse(run.out);
  EXPECT_EQ(result["first_seq"], 2);
  EXPECT_EQ(result["duplicates"], 1);
  EXPECT_EQ(result["sealed"], true);

  // Sealed: refused, with the server's code and message.
  run = Admin({"upload", "hand-1/s1", "--mocap", mocap_path_, "--batch-frames", "1000"});
  EXPECT_EQ(run.exit_code, 19);
  EXPECT_THAT(run.err, StartsWith("calibctl: FAILED_PRECONDITION: "));
  EXPECT_THAT(run.err, HasSubstr("sealed"));
  // Only this call's commits are counted, not the 3 batches already there.
  EXPECT_THAT(run.err, HasSubstr("(this upload committed 0 of its 3 batches; the session held 3 "
                                 "before it)"));
}

TEST_F(CalibctlTest, ErrorsHaveCodeNamesAndExitStatuses) {
  // No token at all: UNAUTHENTICATED with a hint.
  CommandRun run = Calibctl({"--server", server_, "robot", "list"});
  EXPECT_EQ(run.exit_code, 26);
  EXPECT_THAT(run.err, StartsWith("calibctl: UNAUTHENTICATED: "));
  EXPECT_THAT(run.err, HasSubstr("hint: no token configured"));

  // The token from the environment works.
  run = Calibctl({"robot", "list"},
                 {"CALIB_SERVER=" + server_, "CALIB_TOKEN=" + calibd_->admin_token()});
  EXPECT_EQ(run.exit_code, 0) << run.err;

  run = Admin({"robot", "show", "nope"});
  EXPECT_EQ(run.exit_code, 15);
  EXPECT_THAT(run.err, StartsWith("calibctl: NOT_FOUND: "));

  run = Admin({"session", "show", "a/b/c"});
  EXPECT_EQ(run.exit_code, 13);
  EXPECT_THAT(run.err, HasSubstr("expected ROBOT/SESSION or robots/ROBOT/sessions/SESSION"));

  // A bad CSV fails before anything is sent, naming file, line and column.
  ASSERT_EQ(Admin({"robot", "create", "hand-1", "--builtin", "shadow_hand"}).exit_code, 0);
  ASSERT_EQ(Admin({"session", "create", "hand-1", "s1", "--kind", "tracking"}).exit_code, 0);
  const std::string bad = dir_ + "/bad.csv";
  std::ofstream(bad) << "timestamp_s,ff_ext.x,ff_ext.y,ff_ext.z\n0,1,2,3\n1,1,abc,3\n";
  run = Admin({"upload", "hand-1/s1", "--mocap", bad});
  EXPECT_EQ(run.exit_code, 13);
  EXPECT_EQ(run.err,
            "calibctl: INVALID_ARGUMENT: " + bad + ":3: column 'ff_ext.y': not a number: 'abc'\n");

  // Usage errors exit 2.
  EXPECT_EQ(Calibctl({"session", "create", "hand-1", "s2", "--kind", "sideways"}).exit_code, 2);
  EXPECT_EQ(Calibctl({"frobnicate"}).exit_code, 2);
  EXPECT_EQ(Calibctl({"--help"}).exit_code, 0);
}

// A simulated robot (20 s tracking, 10 s th-ff loop closure), calibrated
// end to end: watch lines, the report, list, JSON, export and validate.
TEST_F(CalibctlTest, CalibrateShowExportValidate) {
  CommandRun run = Admin({"simulate", "--out", dir_ + "/sim", "--seed", "7", "--duration-s", "20",
                          "--loop-duration-s", "10", "--loops", "th-ff", "--upload", "hand-1"});
  ASSERT_EQ(run.exit_code, 0) << run.err;

  run = Admin({"calibrate", "hand-1", "--session", "tracking", "--session", "hand-1/loop-th-ff",
               "--id", "cal-1"});
  ASSERT_EQ(run.exit_code, 0) << run.out << run.err;
  // Not a terminal: one plain line per stage, then the report.
  EXPECT_THAT(run.out, HasSubstr("created robots/hand-1/calibrations/cal-1; watching it"));
  EXPECT_THAT(run.out, HasSubstr("\ncalibrate: alignment ("));
  EXPECT_THAT(run.out, HasSubstr("robots/hand-1/calibrations/cal-1 succeeded in "));
  EXPECT_THAT(run.out, HasSubstr("  state:      succeeded\n"));
  EXPECT_THAT(run.out, HasSubstr("joints (24):\n  JOINT  KIND"));
  EXPECT_THAT(run.out, HasSubstr("CHANGE VS MANUAL (deg)  1-SIGMA RMS (deg)  ZERO 1-SIGMA (deg)  WARNINGS"));
  EXPECT_THAT(run.out, HasSubstr("loop test (fingertip contact error, mm):"));
  EXPECT_THAT(run.out, HasSubstr("robots/hand-1/sessions/loop-th-ff  th-ff  manual"));
  EXPECT_THAT(run.out, HasSubstr("transform (mocap -> model"));
  EXPECT_THAT(run.out, HasSubstr("marker residual: "));
  EXPECT_THAT(run.out, HasSubstr("\nmodel fidelity: "));
  EXPECT_THAT(run.out, HasSubstr("  kinematic identification: "));

  run = Admin({"--json", "calibration", "show", "robots/hand-1/calibrations/cal-1"});
  ASSERT_EQ(run.exit_code, 0) << run.err;
  nlohmann::json shown = nlohmann::json::parse(run.out);
  EXPECT_EQ(shown["calibration"]["state"], "SUCCEEDED");
  EXPECT_EQ(shown["calibration"]["summary"]["joints_calibrated"], 24);
  EXPECT_EQ(shown["result"]["joints"].size(), 24u);
  ASSERT_EQ(shown["result"]["loop_test"].size(), 1u);
  // The loop test is the calibration's point: it must beat the manual tables.
  EXPECT_LT(shown["result"]["loop_test"][0]["calibrated"]["mean_m"].get<double>(),
            shown["result"]["loop_test"][0]["manual"]["mean_m"].get<double>());

  run = Admin({"calibration", "list", "hand-1", "--state", "succeeded"});
  ASSERT_EQ(run.exit_code, 0) << run.err;
  EXPECT_THAT(run.out, HasSubstr("robots/hand-1/calibrations/cal-1  succeeded  done   100%"));
  run = Admin({"calibration", "list", "hand-1", "--state", "failed"});
  EXPECT_EQ(run.out, "no failed calibrations in robots/hand-1\n");

  const std::string yaml = dir_ + "/calibration.yaml";
  run = Admin({"calibration", "export", "hand-1/cal-1", "--format", "shadow-yaml", "--out", yaml,
               "--max-error-deg", "0.02"});
  ASSERT_EQ(run.exit_code, 0) << run.err;
  EXPECT_THAT(run.out, StartsWith("wrote " + yaml + " ("));
  EXPECT_THAT(run.out, HasSubstr("max table points: "));
  EXPECT_THAT(run.out, HasSubstr("(bound 0.02 deg)"));
  EXPECT_THAT(ReadAll(yaml), HasSubstr("robots/hand-1/calibrations/cal-1"));
  run = Admin({"calibration", "export", "hand-1/cal-1", "--format", "json", "--out", "-"});
  ASSERT_EQ(run.exit_code, 0) << run.err;
  EXPECT_EQ(nlohmann::json::parse(run.out)["schema"], "calib.calibration/1");

  // The robot alone names its active calibration: none until one is set.
  run = Admin({"calibration", "export", "hand-1", "--format", "shadow-yaml", "--out", "-"});
  EXPECT_EQ(run.exit_code, 19) << run.err;  // 10 + FAILED_PRECONDITION
  EXPECT_THAT(run.err, HasSubstr("robots/hand-1 has no active calibration"));
  run = Admin({"calibration", "activate", "hand-1/cal-1", "--reason", "first"});
  ASSERT_EQ(run.exit_code, 0) << run.err;
  EXPECT_THAT(run.out, StartsWith("robots/hand-1: active calibration cal-1 (was none (manual "
                                  "tables); change 1 at "));
  run = Admin({"calibration", "activate", "hand-1/cal-1"});
  EXPECT_THAT(run.out, HasSubstr("cal-1 is already active (since change 1 at "));
  run = Admin({"robot", "show", "hand-1"});
  EXPECT_THAT(run.out, HasSubstr("  active:     robots/hand-1/calibrations/cal-1 since "));
  const std::string active_yaml = dir_ + "/active.yaml";
  run = Admin({"calibration", "export", "hand-1", "--format", "shadow-yaml", "--out", active_yaml,
               "--max-error-deg", "0.02"});
  ASSERT_EQ(run.exit_code, 0) << run.err;
  EXPECT_EQ(ReadAll(active_yaml), ReadAll(yaml));
  run = Admin({"calibration", "history", "hand-1"});
  ASSERT_EQ(run.exit_code, 0) << run.err;
  EXPECT_THAT(run.out, HasSubstr("none (manual tables)  cal-1"));
  EXPECT_THAT(run.out, HasSubstr("(admin)  first\n"));
  const std::string mjcf = dir_ + "/corrected.xml";
  run = Admin({"calibration", "export", "hand-1/cal-1", "--format", "mjcf", "--out", mjcf});
  ASSERT_EQ(run.exit_code, 0) << run.err;
  EXPECT_THAT(ReadAll(mjcf), HasSubstr("<mujoco model=\"shadow_hand\">"));
  // --max-error-deg belongs to shadow-yaml only.
  EXPECT_EQ(Admin({"calibration", "export", "hand-1/cal-1", "--format", "paper", "--max-error-deg",
                   "0.1"})
                .exit_code,
            13);

  run = Admin({"validate", "hand-1/cal-1", "--session", "loop-th-ff"});
  ASSERT_EQ(run.exit_code, 0) << run.err;
  // Both the manual tables and the calibration, on the same frames.
  EXPECT_THAT(run.out, HasSubstr("th-ff  manual"));
  EXPECT_THAT(run.out, HasSubstr("cal-1"));
  run = Admin({"--json", "validate", "hand-1/manual", "--session", "hand-1/loop-th-ff"});
  ASSERT_EQ(run.exit_code, 0) << run.err;
  EXPECT_GT(nlohmann::json::parse(run.out)["calibrated"]["mean_m"].get<double>(), 0);
  // A tracking session has no loop test.
  EXPECT_EQ(Admin({"validate", "hand-1/cal-1", "--session", "tracking"}).exit_code, 19);
}

// Scripts get one JSON document from simulate --json, uploads included, and
// every subcommand's --help ends in an example.
TEST_F(CalibctlTest, SimulateJsonIsOneDocumentAndHelpHasExamples) {
  CommandRun run = Admin({"--json", "simulate", "--out", dir_ + "/js", "--duration-s", "1",
                          "--loop-duration-s", "1", "--loops", "th-ff", "--upload", "js"});
  ASSERT_EQ(run.exit_code, 0) << run.err;
  const nlohmann::json json = nlohmann::json::parse(run.out, nullptr, false);
  ASSERT_FALSE(json.is_discarded()) << run.out;
  EXPECT_EQ(json["robot"], "robots/js");
  ASSERT_EQ(json["sessions"].size(), 2u);
  EXPECT_EQ(json["sessions"][0]["kind"], "tracking");
  EXPECT_EQ(json["sessions"][1]["kind"], "loop_closure");
  ASSERT_EQ(json["uploads"].size(), 2u);
  for (int k = 0; k < 2; ++k) {
    EXPECT_EQ(json["uploads"][k]["session_mocap_frames"], json["sessions"][k]["mocap_frames"]);
    EXPECT_EQ(json["uploads"][k]["sealed"], true);
  }

  for (const std::vector<std::string>& command :
       std::vector<std::vector<std::string>>{{"robot", "create"},
                                             {"robot", "list"},
                                             {"robot", "show"},
                                             {"robot", "delete"},
                                             {"session", "create"},
                                             {"session", "list"},
                                             {"session", "show"},
                                             {"session", "seal"},
                                             {"session", "delete"},
                                             {"upload"},
                                             {"download"},
                                             {"calibrate"},
                                             {"calibration", "list"},
                                             {"calibration", "show"},
                                             {"calibration", "cancel"},
                                             {"calibration", "export"},
                                             {"validate"},
                                             {"report"},
                                             {"health"},
                                             {"simulate"}}) {
    std::vector<std::string> args = command;
    args.push_back("--help");
    run = Calibctl(args);
    EXPECT_EQ(run.exit_code, 0) << command[0];
    const size_t example = run.out.find("\nExample:\n  calibctl ");
    ASSERT_NE(example, std::string::npos) << command[0] << ": " << run.out;
    EXPECT_THAT(run.out.substr(example), HasSubstr(" " + command.back() + " ")) << command[0];
  }
}

// A job that fails in the engine ends calibctl with 10 + the job's code; one
// cancelled while watched ends it with 11 (CANCELLED).
TEST_F(CalibctlTest, FailedAndCancelledCalibrationsExitWithTheirCodes) {
  // Half a second of tracking: too little to estimate the clock offset.
  ASSERT_EQ(Admin({"simulate", "--out", dir_ + "/tiny", "--duration-s", "0.5", "--loops", "none",
                   "--upload", "tiny"})
                .exit_code,
            0);
  CommandRun run = Admin({"calibrate", "tiny", "--session", "tracking", "--id", "bad"});
  ASSERT_NE(run.exit_code, 0) << run.out;
  run = Admin({"--json", "calibration", "show", "tiny/bad"});
  ASSERT_EQ(run.exit_code, 0) << run.err;
  nlohmann::json shown = nlohmann::json::parse(run.out);
  ASSERT_EQ(shown["calibration"]["state"], "FAILED");
  EXPECT_TRUE(shown["result"].is_null());
  const int code = shown["calibration"]["error_code"];
  run = Admin({"calibrate", "tiny", "--session", "tracking", "--id", "bad-again"});
  EXPECT_EQ(run.exit_code, 10 + code);
  EXPECT_THAT(run.out, HasSubstr("robots/tiny/calibrations/bad-again failed at stage "));
  EXPECT_THAT(run.err, StartsWith("calibctl: " +
                                  absl::StatusCodeToString(static_cast<absl::StatusCode>(code)) +
                                  ": robots/tiny/calibrations/bad-again failed: "));
  // It fails at the clock offset: the hint names the CLI flag, and the
  // message neither the proto field nor a joint by index.
  EXPECT_EQ(shown["calibration"]["current_stage"], "STAGE_CLOCK_OFFSET") << run.err;
  EXPECT_THAT(run.err, HasSubstr("\n  hint: give the sensor - mocap clock offset: calibctl "
                                 "calibrate ... --clock-offset-ms MS\n"));
  EXPECT_THAT(run.err, ::testing::Not(HasSubstr("clock_offset_s")));
  EXPECT_THAT(run.err, ::testing::Not(::testing::ContainsRegex("joint [0-9]")));
  // Beyond the server's 10 s bound, or NaN: a usage error naming the flag.
  for (const std::string value : {"20000", "nan"}) {
    run = Admin({"calibrate", "tiny", "--session", "tracking", "--clock-offset-ms", value});
    EXPECT_EQ(run.exit_code, 2) << value;
    EXPECT_THAT(run.err, HasSubstr("--clock-offset-ms: must be a number of milliseconds within "
                                   "-10000..10000, got " +
                                   value));
    run = Admin({"validate", "tiny/bad", "--session", "tracking", "--clock-offset-ms", value});
    EXPECT_EQ(run.exit_code, 2) << value;
  }

  // Cancel while queued or running; the re-created job (same id and request
  // id) is the same one, so `calibrate` watches it to its cancelled end.
  ASSERT_EQ(Admin({"simulate", "--out", dir_ + "/sim", "--duration-s", "20", "--loops", "none",
                   "--upload", "hand-1"})
                .exit_code,
            0);
  run = Admin({"calibrate", "hand-1", "--session", "tracking", "--id", "c1", "--request-id", "r1",
               "--no-wait"});
  ASSERT_EQ(run.exit_code, 0) << run.err;
  EXPECT_EQ(run.out, "created robots/hand-1/calibrations/c1 (queued)\n");
  run = Admin({"calibration", "cancel", "hand-1/c1"});
  ASSERT_EQ(run.exit_code, 0) << run.err;
  EXPECT_THAT(run.out, ::testing::AnyOf(StartsWith("cancelled robots/hand-1/calibrations/c1"),
                                        StartsWith("cancel requested: ")));
  run = Admin({"calibrate", "hand-1", "--session", "tracking", "--id", "c1", "--request-id", "r1"});
  EXPECT_EQ(run.exit_code, 11) << run.out << run.err;
  EXPECT_THAT(run.err, HasSubstr("CANCELLED: robots/hand-1/calibrations/c1 was cancelled"));
}

// gRPC aborts (SIGABRT) on a header value it cannot send; calibctl must
// refuse such a token first, as a usage error naming the character, from
// whichever source the token came.
TEST_F(CalibctlTest, BadTokensAreUsageErrorsNotAborts) {
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"tok\tx", "character 4 of the token is a tab (U+0009)"},
      {"tok\nx", "character 4 of the token is a newline (U+000A)"},
      {"tok \xc3\xa9", "character 4 of the token is a space (U+0020)"},
      {"tok\xc3\xa9", "character 4 of the token is '\xc3\xa9' (U+00E9, not ASCII)"},
      {"tok\x7fx", "character 4 of the token is DEL (U+007F, a control character)"},
      {"tok\x01x", "character 4 of the token is a control character (U+0001)"},
      {"", "the token is empty"},
  };
  for (const auto& [token, message] : cases) {
    SCOPED_TRACE(::testing::PrintToString(token));
    CommandRun run = Calibctl({"--server", server_, "--token", token, "robot", "list"});
    EXPECT_EQ(run.exit_code, 2) << run.err;
    EXPECT_EQ(run.err, "calibctl: INVALID_ARGUMENT: --token: " + message +
                           "; a token is visible ASCII (letters, digits, punctuation; no spaces "
                           "or control characters), e.g. calib_ and 40 hex digits\n");
    EXPECT_EQ(run.out, "");

    const std::string file = dir_ + "/bad.token";
    std::ofstream(file) << token << "\n";
    run = Calibctl({"--server", server_, "--token-file", file, "robot", "list"});
    EXPECT_EQ(run.exit_code, 2) << run.err;
    EXPECT_THAT(run.err, HasSubstr("--token-file " + file + ": " + message));

    // The environment: an empty $CALIB_TOKEN means "unset" (no token).
    run = Calibctl({"robot", "list"}, {"CALIB_SERVER=" + server_, "CALIB_TOKEN=" + token});
    if (token.empty()) {
      EXPECT_EQ(run.exit_code, 26) << run.err;
    } else {
      EXPECT_EQ(run.exit_code, 2) << run.err;
      EXPECT_THAT(run.err, HasSubstr("$CALIB_TOKEN: " + message));
    }
  }
  // Health sends no token, so a bad one does not fail it.
  CommandRun run = Calibctl({"--server", server_, "--token", "tok\xc3\xa9", "health"});
  EXPECT_EQ(run.exit_code, 0) << run.err;
  // The good token still works, with a CRLF around it in its file.
  const std::string crlf = dir_ + "/crlf.token";
  std::ofstream(crlf) << calibd_->admin_token() << "\r\n";
  run = Calibctl({"--server", server_, "--token-file", crlf, "robot", "list"});
  EXPECT_EQ(run.exit_code, 0) << run.err;
}

// The container recipe (docker/compose.yaml): `calibd token print` puts the
// admin token alone on stdout, so that $(...) captures exactly it.
TEST_F(CalibctlTest, CalibdTokenPrintGivesExactlyTheAdminToken) {
  // `calibd token SUBCOMMAND --db <this calibd's db> args...`
  auto token_command = [&](const std::string& subcommand, std::vector<std::string> args = {}) {
    args.insert(args.begin(), {std::getenv("CALIBD"), "token", subcommand, "--db",
                               calibd_->db_path()});
    return calib::testing::RunCaptured(std::move(args), {"PATH=/usr/bin:/bin"}, dir_);
  };
  CommandRun run = token_command("print");
  ASSERT_EQ(run.exit_code, 0) << run.err;
  EXPECT_EQ(run.out, calibd_->admin_token() + "\n");
  EXPECT_EQ(run.err, "");
  run = Calibctl({"--server", server_, "--token", run.out.substr(0, run.out.size() - 1), "robot",
                  "list"});
  EXPECT_EQ(run.exit_code, 0) << run.err;

  // Revoked: refused, and nothing on stdout.
  run = token_command("list");
  ASSERT_EQ(run.exit_code, 0) << run.err;
  const size_t id_at = run.out.find("\ntok-");
  ASSERT_NE(id_at, std::string::npos) << run.out;
  const std::string id = run.out.substr(id_at + 1, run.out.find(' ', id_at) - id_at - 1);
  ASSERT_EQ(token_command("revoke", {id}).exit_code, 0);
  run = token_command("print");
  EXPECT_EQ(run.exit_code, 1);
  EXPECT_EQ(run.out, "");
  EXPECT_THAT(run.err, HasSubstr("is not an admin token of " + calibd_->db_path() + " (revoked?)"));
}

TEST_F(CalibctlTest, CalibrationNamesAndUsage) {
  CommandRun run = Admin({"calibration", "show", "a/b/c"});
  EXPECT_EQ(run.exit_code, 13);
  EXPECT_THAT(run.err, HasSubstr("expected ROBOT/CALIBRATION or robots/ROBOT/calibrations/"));
  run = Admin({"calibration", "show", "hand-1/nope"});
  EXPECT_EQ(run.exit_code, 15);
  // One value per --session: the robot after it is still the robot (which
  // does not exist here), not a second session.
  run = Admin({"calibrate", "--session", "s1", "hand-1"});
  EXPECT_EQ(run.exit_code, 15) << run.err;
  EXPECT_THAT(run.err, StartsWith("calibctl: NOT_FOUND: "));
  EXPECT_EQ(Calibctl({"calibration", "export", "hand-1/c", "--format", "yaml"}).exit_code, 2);
  run = Calibctl({"calibrate", "--help"});
  EXPECT_EQ(run.exit_code, 0);
  EXPECT_THAT(run.out, HasSubstr("Example:\n  calibctl calibrate hand-1 --session s1"));
}

}  // namespace
}  // namespace calib::client
