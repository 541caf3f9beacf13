// calibctl report end to end: the real calibd on loopback with a real SQLite
// file, sessions simulated and uploaded by calibctl, calibrated on the
// server, the report written by calibctl and rendered by headless Chromium
// (Debian's `chromium`) with name resolution switched off. Checks the
// rendered DOM's sections, one set of charts per joint with its 1-sigma band
// and verdict, the loop-test pairs and their contact error over time, that
// every counted warning is listed, that the page fetched nothing (Chromium's net log) and that a screenshot
// renders. Skips when Chromium is not installed.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "tests/calibd_process.h"

namespace calib::testing {
namespace {

using ::testing::HasSubstr;

std::string Calibctl() {
  const char* path = std::getenv("CALIBCTL");
  return path ? path : "";
}

// $CHROMIUM, else Debian's /usr/bin/chromium; empty when neither runs.
std::string Chromium() {
  const char* env = std::getenv("CHROMIUM");
  const std::string path = env ? env : "/usr/bin/chromium";
  return access(path.c_str(), X_OK) == 0 ? path : "";
}

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

int Count(const std::string& text, const std::string& needle) {
  int n = 0;
  for (size_t at = text.find(needle); at != std::string::npos; at = text.find(needle, at + 1)) ++n;
  return n;
}

// Runs `calibctl --server ... --token ... args...`; returns stdout.
std::string RunCalibctl(const CalibdProcess& calibd, std::vector<std::string> args) {
  std::vector<std::string> argv = {Calibctl(), "--server",
                                   "127.0.0.1:" + std::to_string(calibd.port()), "--token",
                                   calibd.admin_token()};
  argv.insert(argv.end(), args.begin(), args.end());
  std::string out;
  const int code = RunCommand(argv, &out);
  EXPECT_EQ(code, 0) << args[0] << ":\n" << out;
  return out;
}

// Headless Chromium on `page` with every host name unresolvable, its net log
// in <dir>/<tag>.netlog.json, its own profile, stderr to <dir>/chromium.log.
// `mode` is e.g. "--dump-dom" or "--screenshot=FILE --window-size=1366,900".
// Returns stdout.
std::string RunChromium(const std::string& dir, const std::string& tag, const std::string& page,
                        const std::string& mode) {
  const std::string command =
      Chromium() +
      " --headless --no-sandbox --disable-gpu --no-first-run --disable-extensions"
      " --host-resolver-rules='MAP * ~NOTFOUND' --user-data-dir=" +
      dir + "/profile-" + tag + " --log-net-log=" + dir + "/" + tag + ".netlog.json " + mode +
      " file://" + page + " 2>>" + dir + "/chromium.log";
  std::string out;
  const int code = RunCommand({"/usr/bin/timeout", "180", "/bin/sh", "-c", command}, &out);
  EXPECT_EQ(code, 0) << command << "\nsee " << dir << "/chromium.log";
  // The profile is tens of MB of caches nobody reads.
  std::filesystem::remove_all(dir + "/profile-" + tag);
  return out;
}

// The URLs the page itself asked for, from a Chromium net log: requests whose
// network isolation key is the file:// page's (Chromium's own background
// requests, blocked by the resolver rules anyway, carry other keys).
std::vector<std::string> PageFetches(const std::string& netlog_path) {
  const nlohmann::json log = nlohmann::json::parse(ReadFile(netlog_path), nullptr, false);
  EXPECT_FALSE(log.is_discarded()) << netlog_path << " is not JSON";
  std::vector<std::string> urls;
  if (log.is_discarded()) return urls;
  int start_job = -1;
  for (const auto& [name, id] : log["constants"]["logEventTypes"].items()) {
    if (name == "URL_REQUEST_START_JOB") start_job = id.get<int>();
  }
  EXPECT_GE(start_job, 0) << "no URL_REQUEST_START_JOB in " << netlog_path;
  for (const nlohmann::json& e : log["events"]) {
    if (e.value("type", -1) != start_job || !e.contains("params")) continue;
    const nlohmann::json& p = e["params"];
    const std::string key = p.value("network_isolation_key", "");
    if (key.find("file://") != std::string::npos) urls.push_back(p.value("url", ""));
  }
  return urls;
}

class ReportE2eTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (Calibctl().empty()) GTEST_SKIP() << "CALIBCTL not set: run through ctest";
    if (Chromium().empty()) {
      GTEST_SKIP() << "chromium not installed (/usr/bin/chromium or $CHROMIUM): apt-get "
                      "install chromium";
    }
  }
};

// The detector below sees a page's fetch: a page with an external image
// shows it in the net log. Without this the report's check could pass
// vacuously.
TEST_F(ReportE2eTest, NetLogShowsAPagesFetch) {
  const std::string dir = TempDir("report-netlog");
  const std::string page = dir + "/fetching.html";
  std::ofstream(page) << "<!DOCTYPE html><html><body><img src=\"http://calib-report-test.invalid/"
                         "x.png\"/><p>x</p></body></html>";
  RunChromium(dir, "control", page, "--dump-dom");
  EXPECT_THAT(PageFetches(dir + "/control.netlog.json"),
              ::testing::Contains(HasSubstr("calib-report-test.invalid")));
}

TEST_F(ReportE2eTest, ReportRendersInChromiumWithoutFetching) {
  const std::string dir = TempDir("report-e2e");
  CalibdProcess calibd = CalibdProcess::StartOrDie(dir);
  RunCalibctl(calibd, {"simulate", "--out", dir + "/sim", "--seed", "11", "--duration-s", "30",
                       "--loop-duration-s", "10", "--loops", "th-ff,th-mf", "--upload", "hand"});
  RunCalibctl(calibd, {"calibrate", "hand", "--id", "rep", "--session", "tracking", "--session",
                       "loop-th-ff", "--session", "loop-th-mf"});
  const std::string page = dir + "/report.html";
  const nlohmann::json written = nlohmann::json::parse(
      RunCalibctl(calibd, {"--json", "report", "hand/rep", "--out", page}), nullptr, false);
  ASSERT_FALSE(written.is_discarded());
  const int joints = written.value("joints", 0);
  EXPECT_EQ(joints, 24);
  EXPECT_EQ(written.value("loop_tests", 0), 2);
  EXPECT_EQ(written.value("plotted_session", ""), "robots/hand/sessions/tracking");
  EXPECT_GT(written.value("sensor_samples", 0), 25000);  // 30 s at 1 kHz
  const std::string html = ReadFile(page);
  ASSERT_EQ(html.size(), written.value("bytes", size_t{0}));
  std::printf("report of a 30 s session: %zu bytes\n", html.size());
  for (const char* bad : {"http:", "https:", "src=", "<script", "<link", "url("}) {
    EXPECT_THAT(html, ::testing::Not(HasSubstr(bad))) << bad;
  }

  // Errors: an unknown calibration (NOT_FOUND: 10 + 5), a session without
  // angles (INVALID_ARGUMENT: 10 + 3).
  const std::vector<std::string> connect = {
      Calibctl(), "--server",           "127.0.0.1:" + std::to_string(calibd.port()),
      "--token",  calibd.admin_token(), "report"};
  std::vector<std::string> argv = connect;
  argv.insert(argv.end(), {"hand/nope", "--out", dir + "/nope.html"});
  EXPECT_EQ(RunCommand(argv), 15);
  argv = connect;
  argv.insert(argv.end(), {"hand/rep", "--session", "loop-th-ff", "--out", dir + "/loop.html"});
  EXPECT_EQ(RunCommand(argv), 13);

  const std::string dom = RunChromium(dir, "dom", page, "--dump-dom");
  for (const char* id : {"summary", "joints", "loop-test", "markers", "warnings", "details"}) {
    EXPECT_THAT(dom, HasSubstr(std::string("<section id=\"") + id + "\"")) << id;
  }
  EXPECT_EQ(Count(dom, "<section class=\"joint\""), joints);
  EXPECT_EQ(Count(dom, "class=\"chart time\""), joints);
  EXPECT_EQ(Count(dom, "class=\"chart curve\""), joints);
  EXPECT_EQ(Count(dom, "class=\"chart difference\""), joints);
  for (const char* joint : {"FFJ3", "THJ5", "WRJ1"}) {
    EXPECT_THAT(dom, HasSubstr(std::string("data-joint=\"") + joint + "\"")) << joint;
  }
  EXPECT_THAT(dom, HasSubstr("data-pair=\"th–ff\""));
  EXPECT_THAT(dom, HasSubstr("data-pair=\"th–mf\""));
  // The simulator's data produce fit samples, manual and new lines.
  EXPECT_GE(Count(dom, "<title>data points</title>"), joints - 2);
  EXPECT_GE(Count(dom, "<title>manual</title>"), 2 * joints);
  EXPECT_EQ(PageFetches(dir + "/dom.netlog.json"), std::vector<std::string>{});
  // The report reads each curve as the server sampled it (curve_points).
  EXPECT_THAT(dom, ::testing::Not(HasSubstr("curve_points differ")));
  // Accuracy: each calibrated joint's 1-sigma band on both curve plots and
  // its verdict; the loop test's contact error over time per pair, manual
  // and new (the series calibd's engine recorded); every warning listed.
  const int verdicts = Count(dom, "<p class=\"verdict\"");
  std::printf("%d joints with a verdict, %d new recommended, %d no measurable difference\n",
              verdicts, Count(dom, "data-verdict=\"new_recommended\""),
              Count(dom, "data-verdict=\"no_measurable_difference\""));
  EXPECT_GE(verdicts, joints - 2);
  EXPECT_EQ(Count(dom, "data-verdict=\"no_band\""), 0);
  EXPECT_EQ(Count(dom, "<title>new ± 1σ</title>"), 2 * verdicts);
  EXPECT_EQ(Count(dom, "class=\"chart loop-time\""), 2);
  EXPECT_THAT(dom, HasSubstr("th–ff: contact error over time (loop-th-ff)"));
  EXPECT_THAT(dom, HasSubstr("th–mf: contact error over time (loop-th-mf)"));
  const size_t loops = dom.find("<div class=\"loops\">");
  ASSERT_NE(loops, std::string::npos);
  const std::string loop_charts = dom.substr(loops, dom.find("</div>", loops) - loops);
  EXPECT_EQ(Count(loop_charts, "<title>manual</title>"), 2);
  EXPECT_EQ(Count(loop_charts, "<title>new</title>"), 2);
  EXPECT_THAT(loop_charts, ::testing::Not(HasSubstr("no time series")));
  const size_t warnings = dom.find("<section id=\"warnings\">");
  ASSERT_NE(warnings, std::string::npos);
  const std::string listed = dom.substr(warnings, dom.find("</section>", warnings) - warnings);
  const size_t counted = dom.find("<a href=\"#warnings\">");
  ASSERT_NE(counted, std::string::npos);
  const int header_count = std::atoi(dom.c_str() + counted + std::strlen("<a href=\"#warnings\">"));
  std::printf("warnings: %d in the header, %d listed\n", header_count, Count(listed, "<li>"));
  EXPECT_EQ(Count(listed, "<li>"), header_count);
  EXPECT_THAT(listed, HasSubstr("<h2>Warnings (" + std::to_string(header_count) + ")</h2>"));

  const std::string shot = dir + "/report.png";
  RunChromium(dir, "shot", page, "--screenshot=" + shot + " --window-size=1366,900");
  const std::string png = ReadFile(shot);
  ASSERT_GT(png.size(), 10000u) << shot;
  EXPECT_EQ(png.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8));
  // IHDR: width and height, big-endian, at offsets 16 and 20.
  auto be32 = [&png](size_t at) {
    uint32_t v = 0;
    for (size_t i = 0; i < 4; ++i) v = (v << 8) | static_cast<unsigned char>(png[at + i]);
    return v;
  };
  EXPECT_EQ(be32(16), 1366u);
  EXPECT_EQ(be32(20), 900u);
  EXPECT_EQ(PageFetches(dir + "/shot.netlog.json"), std::vector<std::string>{});
  std::printf("screenshot: %s (%zu bytes)\n", shot.c_str(), png.size());
}

}  // namespace
}  // namespace calib::testing
