#include "client/report/report_html.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <tinyxml2.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <regex>
#include <string>

#include "absl/strings/str_cat.h"

namespace calib::report {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

constexpr char kCal[] = "robots/hand/calibrations/cal-1";
constexpr char kTracking[] = "robots/hand/sessions/tracking";
constexpr float kNaNf = std::numeric_limits<float>::quiet_NaN();

int Count(const std::string& text, const std::string& needle) {
  int n = 0;
  for (size_t at = text.find(needle); at != std::string::npos; at = text.find(needle, at + 1)) ++n;
  return n;
}

void AddPoint(google::protobuf::RepeatedPtrField<calib::v1::CalibrationPoint>* points, double raw,
              double deg) {
  calib::v1::CalibrationPoint* p = points->Add();
  p->set_raw(raw);
  p->set_angle_deg(deg);
}

void AddSensor(calib::v1::Robot& robot, const std::string& joint, calib::v1::SensorKind kind,
               std::vector<std::pair<double, double>> table) {
  calib::v1::JointSensor* s = robot.mutable_config()->add_sensors();
  s->set_joint(joint);
  s->set_kind(kind);
  for (const auto& [raw, deg] : table) AddPoint(s->mutable_manual_calibration(), raw, deg);
}

// A fitted affine joint: angle = (raw - 2000) * 0.0009 rad, over raw 1400..2600.
calib::v1::JointResult* AddFitted(calib::v1::CalibrationResult& r, const std::string& joint,
                                  int fit_samples) {
  calib::v1::JointResult* j = r.add_joints();
  j->set_joint(joint);
  j->set_kind(calib::v1::POTENTIOMETER);
  j->set_joint_status(v1::JOINT_OK);
  j->mutable_affine()->set_slope_rad_per_count(0.0009);
  j->mutable_affine()->set_offset_rad(-1.8);
  j->set_correction_gain(1);
  j->set_raw_min(1400);
  j->set_raw_max(2600);
  j->set_residual_rms_deg(0.21);
  j->set_samples(4000);
  j->set_covered_range_fraction(0.8);
  j->set_max_change_vs_manual_deg(1.7);
  for (int i = 0; i <= 32; ++i) {
    const double raw = 1400 + 1200.0 * i / 32;
    AddPoint(j->mutable_curve_points(), raw, (raw - 2000) * 0.0009 * 180 / M_PI);
  }
  for (int i = 0; i < fit_samples; ++i) {
    const double raw = 1400 + 1200.0 * i / fit_samples;
    AddPoint(j->mutable_fit_samples(), raw, (raw - 2000) * 0.0009 * 180 / M_PI + 0.3);
  }
  // A 1-sigma band of 0.05 deg at 21 points of the range.
  for (int i = 0; i <= 20; ++i) {
    calib::v1::SigmaPoint* p = j->add_sigma_band();
    p->set_raw(1400 + 60 * i);
    p->set_sigma_deg(0.05);
  }
  j->set_sigma_rms_deg(0.05);
  return j;
}

// The fitted curve's angle at `raw`, deg.
double FittedDeg(double raw) { return (raw - 2000) * 0.0009 * 180 / M_PI; }

// The section of `html` with id `id`.
std::string Section(const std::string& html, const std::string& id) {
  const size_t at = html.find(absl::StrCat("<section id=\"", id, "\""));
  if (at == std::string::npos) return "";
  return html.substr(at, html.find("</section>", at) - at);
}

// A hand-built succeeded calibration of three joints (two fitted, one kept
// manual), two markers, two loop tests and `seconds` of a tracking session
// (frames at `frame_hz`, sensors at 1 kHz).
ReportInput MakeInput(double seconds = 5, double frame_hz = 100, int extra_joints = 0) {
  ReportInput in;
  in.calibration.set_name(kCal);
  in.calibration.set_state(calib::v1::Calibration::SUCCEEDED);
  in.calibration.add_sessions(kTracking);
  in.calibration.add_sessions("robots/hand/sessions/loop-th-ff");
  in.calibration.mutable_create_time()->set_seconds(1714564800);
  in.calibration.mutable_start_time()->set_seconds(1714564801);
  in.calibration.mutable_finish_time()->set_seconds(1714564812);
  in.calibration.mutable_summary()->set_joints_calibrated(2 + extra_joints);
  in.calibration.mutable_summary()->set_joints_kept_manual(1);
  in.robot.set_name("robots/hand");
  in.robot.set_builtin_model("shadow_hand");
  calib::v1::CalibrationResult& r = in.result;
  r.set_name(kCal);
  r.set_clock_offset_s(0.008);
  r.set_clock_offset_estimated(true);
  r.set_residual_rms_m(0.00073);

  std::vector<std::string> joints = {"FFJ3", "MFJ3"};
  for (int k = 0; k < extra_joints; ++k) joints.push_back(absl::StrCat("XXJ", k));
  for (const std::string& joint : joints) {
    // MFJ3's manual table is the new curve itself: no measurable difference;
    // the others' are degrees off it.
    AddSensor(in.robot, joint, calib::v1::POTENTIOMETER,
              joint == "MFJ3"
                  ? std::vector<std::pair<double, double>>{{1000, FittedDeg(1000)},
                                                          {3000, FittedDeg(3000)}}
                  : std::vector<std::pair<double, double>>{{1000, -40}, {2000, 0}, {3000, 55}});
    AddFitted(r, joint, joint == "FFJ3" ? 0 : 400)  // FFJ3: fit_samples empty
        ->add_warnings("weak_zero: the priors of <m1> & m2 fix it only to 0.30 deg");
  }
  AddSensor(in.robot, "THJ5", calib::v1::POTENTIOMETER, {{500, -60}, {3500, 60}});
  calib::v1::JointResult* kept = r.add_joints();
  kept->set_joint("THJ5");
  kept->set_kind(calib::v1::POTENTIOMETER);
  kept->set_joint_status(v1::JOINT_UNOBSERVED);
  kept->set_message("no frame gave a valid marker angle");
  kept->set_correction_gain(1);
  joints.push_back("THJ5");

  for (const char* id : {"m1", "m2"}) {
    calib::v1::Marker* m = in.robot.mutable_config()->add_markers();
    m->set_id(id);
    m->set_body("ffdistal");
    calib::v1::MarkerResult* mr = r.add_markers();
    mr->set_id(id);
    for (double v : {0.001, 0.002, 0.03}) mr->add_measured_m(v);
    for (double v : {0.0012, 0.0021, 0.0305}) mr->add_identified_m(v);
    mr->set_shift_m(0.00055);
    mr->set_visible_samples(1000);
    mr->set_residual_rms_m(0.0007);
  }
  calib::v1::LoopTestResult* loop = r.add_loop_test();
  loop->set_session("robots/hand/sessions/loop-th-ff");
  loop->set_thumb("th");
  loop->set_finger("ff");
  loop->mutable_manual()->set_frames(4800);
  loop->mutable_manual()->set_mean_m(0.00242);
  loop->mutable_manual()->set_p95_m(0.00786);
  loop->mutable_calibrated()->set_frames(4800);
  loop->mutable_calibrated()->set_mean_m(0.00004);
  loop->mutable_calibrated()->set_p95_m(0.0001);
  // 10 s of contact error: manual 2-3 mm, new 0.04 mm.
  for (int i = 0; i < 400; ++i) {
    loop->add_time_s(120 + 0.025 * i);
    loop->add_manual_error_m(static_cast<float>(0.0025 + 0.0005 * std::sin(0.05 * i)));
    loop->add_calibrated_error_m(0.00004f);
  }
  calib::v1::LoopTestResult* no_manual = r.add_loop_test();
  *no_manual = *loop;
  no_manual->set_finger("mf");
  no_manual->set_session("robots/hand/sessions/loop-th-mf");
  no_manual->mutable_manual()->Clear();
  no_manual->clear_manual_error_m();
  r.add_warnings("joint THJ5 keeps its manual calibration: <script>alert(1)</script>");
  for (const auto& [stage, seconds] :
       {std::pair{calib::v1::STAGE_ALIGNMENT, 5.5}, std::pair{calib::v1::STAGE_SENSOR_FIT, 1.25}}) {
    calib::v1::StageTime* t = r.add_stage_times();
    t->set_stage(stage);
    t->set_seconds(seconds);
  }
  for (double v : {1, 0, 0, 0, 1, 0, 0, 0, 1}) r.add_rotation(v);
  for (double v : {0.01, 0.02, 0.3}) r.add_translation_m(v);

  // The session: the joints swing as 30 deg * sin(t), frames on the mocap
  // clock, sensors 8 ms ahead; every 50th frame has no estimate.
  calib::v1::SessionAngles* a = r.add_angles();
  a->set_session(kTracking);
  for (const std::string& j : joints) a->add_joints(j);
  for (int f = 0; f < seconds * frame_hz; ++f) {
    const double t = 50 + f / frame_hz;
    a->add_timestamps_s(t);
    for (size_t k = 0; k < joints.size(); ++k) {
      a->add_angles_deg(f % 50 == 7 ? kNaNf : static_cast<float>(30 * std::sin(t + k)));
    }
  }
  in.plotted_session = kTracking;
  in.sensors.joints = joints;
  for (int i = 0; i < seconds * 1000; ++i) {
    const double t_sensor = 50.008 + i * 1e-3;
    in.sensors.timestamps_s.push_back(t_sensor);
    for (size_t k = 0; k < joints.size(); ++k) {
      // Inverse of the fitted curve at the true angle (mocap time t - 8 ms).
      const double deg = 30 * std::sin(t_sensor - 0.008 + k);
      in.sensors.raw.push_back(static_cast<float>(2000 + deg * M_PI / 180 / 0.0009));
    }
  }
  in.generator = "report_html_test";
  return in;
}

TEST(BuildReportHtmlTest, HasEverySectionAndThreeChartsPerJoint) {
  absl::StatusOr<std::string> html = BuildReportHtml(MakeInput());
  ASSERT_TRUE(html.ok()) << html.status();
  for (const char* id : {"summary", "joints", "loop-test", "markers", "warnings", "details"}) {
    EXPECT_THAT(*html, HasSubstr(absl::StrCat("<section id=\"", id, "\""))) << id;
  }
  for (const char* joint : {"FFJ3", "MFJ3", "THJ5"}) {
    EXPECT_THAT(*html, HasSubstr(absl::StrCat("data-joint=\"", joint, "\""))) << joint;
    EXPECT_THAT(*html, HasSubstr(absl::StrCat("<a href=\"#joint-", joint, "\">"))) << joint;
  }
  EXPECT_EQ(Count(*html, "<section class=\"joint\""), 3);
  EXPECT_EQ(Count(*html, "class=\"chart time\""), 3);
  EXPECT_EQ(Count(*html, "class=\"chart curve\""), 3);
  EXPECT_EQ(Count(*html, "class=\"chart difference\""), 3);
  // Header figures.
  EXPECT_THAT(*html, HasSubstr("8.00 ms (estimated)"));
  EXPECT_THAT(*html, HasSubstr("0.73 mm RMS over 2 markers"));
  EXPECT_THAT(*html, HasSubstr("Stage times: alignment 5.5 s; sensor_fit 1.2 s."));
  EXPECT_THAT(*html, HasSubstr("2024-05-01 12:00:00 UTC"));
  // Every axis says its unit.
  EXPECT_THAT(*html, HasSubstr(">time on the mocap clock (s)</text>"));
  EXPECT_THAT(*html, HasSubstr(">raw sensor value (counts)</text>"));
  EXPECT_THAT(*html, HasSubstr(">angle (deg)</text>"));
  EXPECT_THAT(*html, HasSubstr(">contact error (mm)</text>"));
  EXPECT_THAT(*html, HasSubstr(">distance (mm)</text>"));
}

TEST(BuildReportHtmlTest, ReferencesNothingOutsideThePage) {
  absl::StatusOr<std::string> html = BuildReportHtml(MakeInput());
  ASSERT_TRUE(html.ok()) << html.status();
  for (const char* bad : {"http:", "https:", "src=", "url(", "@import", "<script", "<link", "<img",
                          "<iframe", "<object", "xlink:href"}) {
    EXPECT_THAT(*html, Not(HasSubstr(bad))) << bad;
  }
  // Links only to anchors of the page itself.
  const std::regex href("href=\"([^\"]*)\"");
  int links = 0;
  for (auto it = std::sregex_iterator(html->begin(), html->end(), href);
       it != std::sregex_iterator(); ++it) {
    EXPECT_EQ((*it)[1].str().substr(0, 1), "#") << (*it)[1];
    ++links;
  }
  EXPECT_GE(links, 3);
  EXPECT_THAT(*html, HasSubstr("default-src 'none'"));
  // The result's text is escaped, not markup.
  EXPECT_THAT(*html, HasSubstr("&lt;script&gt;alert(1)&lt;/script&gt;"));
  EXPECT_THAT(*html, HasSubstr("&lt;m1&gt; &amp; m2"));
}

TEST(BuildReportHtmlTest, IsWellFormedXml) {
  absl::StatusOr<std::string> html = BuildReportHtml(MakeInput());
  ASSERT_TRUE(html.ok()) << html.status();
  tinyxml2::XMLDocument doc;
  doc.Parse(html->c_str(), html->size());
  ASSERT_EQ(doc.ErrorID(), tinyxml2::XML_SUCCESS) << doc.ErrorStr();
  EXPECT_STREQ(doc.RootElement()->Name(), "html");
}

TEST(BuildReportHtmlTest, KeptJointsSayWhyAndLoopPairsAreListed) {
  absl::StatusOr<std::string> html = BuildReportHtml(MakeInput());
  ASSERT_TRUE(html.ok()) << html.status();
  EXPECT_THAT(*html, HasSubstr("Kept its manual calibration: no frame gave a valid marker "
                               "estimate of its angle (no frame gave a valid marker angle)."));
  // Loop test: both pairs; the one without a manual side has no manual row.
  EXPECT_EQ(Count(*html, "data-pair=\"th–ff\""), 2);
  EXPECT_EQ(Count(*html, "data-pair=\"th–mf\""), 1);
  EXPECT_THAT(*html, HasSubstr(">th–ff (loop-th-ff)</text>"));
  EXPECT_THAT(*html, HasSubstr(">n/a</text>"));
  EXPECT_THAT(*html, HasSubstr(">2.42</text>"));  // manual mean, mm
  // Data points only where the result has fit samples: MFJ3's 400.
  EXPECT_EQ(Count(*html, "<title>data points</title>"), 1);
  EXPECT_THAT(*html, HasSubstr("ffdistal"));
  EXPECT_THAT(*html, HasSubstr("1.2, 2.1, 30.5"));  // identified site, mm
}

// The section of joint `joint`'s card.
std::string Card(const std::string& html, const std::string& joint) {
  const size_t at = html.find(absl::StrCat("data-joint=\"", joint, "\""));
  if (at == std::string::npos) return "";
  return html.substr(at, html.find("</section>", at) - at);
}

TEST(BuildReportHtmlTest, EachJointShowsItsSigmaBandAndAVerdict) {
  absl::StatusOr<std::string> html = BuildReportHtml(MakeInput());
  ASSERT_TRUE(html.ok()) << html.status();
  // The band around the new curve on both curve plots of each fitted joint.
  for (const char* joint : {"FFJ3", "MFJ3"}) {
    const std::string card = Card(*html, joint);
    EXPECT_EQ(Count(card, "<path class=\"area\""), 2) << joint;
    EXPECT_EQ(Count(card, "<title>new ± 1σ</title>"), 2) << joint;
    EXPECT_EQ(Count(card, "<p class=\"verdict\""), 1) << joint;
  }
  EXPECT_EQ(Count(Card(*html, "THJ5"), "class=\"area\""), 0);
  // FFJ3's manual table is degrees off a 0.05 deg band; MFJ3's is the curve.
  EXPECT_THAT(Card(*html, "FFJ3"),
              HasSubstr("data-verdict=\"new_recommended\">Verdict: manual differs by"));
  EXPECT_THAT(Card(*html, "FFJ3"), HasSubstr("σ RMS (up to "));
  EXPECT_THAT(Card(*html, "MFJ3"),
              HasSubstr("data-verdict=\"no_measurable_difference\">Verdict: manual within 0.0σ "
                        "RMS (up to 0.0σ): no measurable difference"));
  EXPECT_THAT(Card(*html, "THJ5"), Not(HasSubstr("Verdict:")));
  // The summary says it too, with the band's RMS; the header tallies them.
  const std::string summary = Section(*html, "summary");
  EXPECT_THAT(summary, HasSubstr("<th>1σ band (deg RMS)</th>"));
  EXPECT_THAT(summary, HasSubstr("new calibration recommended"));
  EXPECT_THAT(summary, HasSubstr("<td>0.050</td>"));
  EXPECT_THAT(summary, HasSubstr("How good each new calibration is"));
  EXPECT_THAT(*html, HasSubstr("1 new recommended, 1 no measurable difference</a>"));
  // The residual is no longer the table's accuracy figure, and is explained.
  EXPECT_THAT(summary, Not(HasSubstr("residual")));
  EXPECT_THAT(Card(*html, "FFJ3"),
              HasSubstr("marker-estimate scatter about the curve 0.210 deg RMS (the per-frame "
                        "estimates' noise"));

  // A band wider than 1 deg: recalibrate (MFJ3's table agrees with the curve).
  ReportInput wide = MakeInput(1);
  for (calib::v1::SigmaPoint& p : *wide.result.mutable_joints(1)->mutable_sigma_band()) {
    p.set_sigma_deg(1.4);
  }
  wide.result.mutable_joints(1)->set_sigma_rms_deg(1.4);
  html = BuildReportHtml(wide);
  ASSERT_TRUE(html.ok()) << html.status();
  EXPECT_THAT(Card(*html, "MFJ3"),
              HasSubstr("Verdict: band wider than 1.0 deg (1.40 deg RMS): recalibrate with more "
                        "range"));
  // No band: no verdict, and nothing drawn.
  ReportInput bandless = MakeInput(1);
  bandless.result.mutable_joints(0)->clear_sigma_band();
  html = BuildReportHtml(bandless);
  ASSERT_TRUE(html.ok()) << html.status();
  EXPECT_THAT(Card(*html, "FFJ3"), HasSubstr("data-verdict=\"no_band\""));
  EXPECT_EQ(Count(Card(*html, "FFJ3"), "class=\"area\""), 0);
}

TEST(BuildReportHtmlTest, WarningsSectionListsEveryWarningTheHeaderCounts) {
  absl::StatusOr<std::string> html = BuildReportHtml(MakeInput());
  ASSERT_TRUE(html.ok()) << html.status();
  // 1 general, FFJ3's and MFJ3's.
  EXPECT_THAT(*html, HasSubstr("<a href=\"#warnings\">3</a>: 1 general, 2 on joints"));
  const std::string warnings = Section(*html, "warnings");
  EXPECT_THAT(warnings, HasSubstr("<h2>Warnings (3)</h2>"));
  EXPECT_EQ(Count(warnings, "<li>"), 3);
  EXPECT_THAT(warnings, HasSubstr("<li><a href=\"#joint-MFJ3\">MFJ3</a>: weak_zero: the priors "
                                  "of &lt;m1&gt; &amp; m2"));
  EXPECT_THAT(warnings, Not(HasSubstr("None.")));
  // Joint warnings alone are listed too (the section used to say "None.").
  ReportInput in = MakeInput(1);
  in.result.clear_warnings();
  html = BuildReportHtml(in);
  ASSERT_TRUE(html.ok());
  EXPECT_EQ(Count(Section(*html, "warnings"), "<li>"), 2);
  EXPECT_THAT(Section(*html, "warnings"), Not(HasSubstr("None.")));
}

TEST(BuildReportHtmlTest, LoopTestDrawsTheContactErrorOverTimePerPair) {
  absl::StatusOr<std::string> html = BuildReportHtml(MakeInput());
  ASSERT_TRUE(html.ok()) << html.status();
  const std::string loop = Section(*html, "loop-test");
  EXPECT_EQ(Count(loop, "class=\"chart loop-time\""), 2);
  EXPECT_THAT(loop, HasSubstr("th–ff: contact error over time (loop-th-ff)"));
  EXPECT_THAT(loop, HasSubstr("th–mf: contact error over time (loop-th-mf)"));
  EXPECT_THAT(loop, HasSubstr(">time since the first frame (s)</text>"));
  // th-ff: manual and new; th-mf has no manual side.
  EXPECT_EQ(Count(loop, "<path class=\"series\""), 3);
  EXPECT_EQ(Count(loop, "<title>manual</title>"), 1);
  EXPECT_EQ(Count(loop, "<title>new</title>"), 2);
  // A result stored before the series existed: the charts say so.
  ReportInput old = MakeInput(1);
  for (calib::v1::LoopTestResult& l : *old.result.mutable_loop_test()) {
    l.clear_time_s();
    l.clear_manual_error_m();
    l.clear_calibrated_error_m();
  }
  html = BuildReportHtml(old);
  ASSERT_TRUE(html.ok());
  EXPECT_EQ(Count(Section(*html, "loop-test"), ">no time series in this result"), 2);
}

TEST(BuildReportHtmlTest, ProblemsOfOneJointAreShownOnItsCard) {
  ReportInput in = MakeInput();
  // A non-monotonic manual table (docs/formats.md §2) for MFJ3.
  calib::v1::JointSensor* s = in.robot.mutable_config()->mutable_sensors(1);
  s->clear_manual_calibration();
  AddPoint(s->mutable_manual_calibration(), 1162, 0);
  AddPoint(s->mutable_manual_calibration(), 2612, 22.5);
  AddPoint(s->mutable_manual_calibration(), 2164, 45);
  in.result.mutable_joints(0)->set_correction_gain(0);
  // MFJ3's sampled curve disagrees with its parameters at one point.
  in.result.mutable_joints(1)->mutable_curve_points(5)->set_angle_deg(99);
  absl::StatusOr<std::string> html = BuildReportHtml(in);
  ASSERT_TRUE(html.ok()) << html.status();
  EXPECT_THAT(*html, HasSubstr("joint MFJ3: manual table: calibration table is not strictly"));
  EXPECT_THAT(*html, HasSubstr("joint FFJ3: correction_gain is 0"));
  EXPECT_THAT(*html, HasSubstr(">no manual table</text>"));
  EXPECT_THAT(*html, HasSubstr("parameters and its curve_points differ by up to"));
  // Consistent input carries none of these.
  absl::StatusOr<std::string> clean = BuildReportHtml(MakeInput());
  ASSERT_TRUE(clean.ok());
  EXPECT_THAT(*clean, Not(HasSubstr("class=\"bad\"")));
}

TEST(BuildReportHtmlTest, RefusesWhatItCannotReport) {
  ReportInput in = MakeInput(1);
  in.calibration.set_state(calib::v1::Calibration::FAILED);
  EXPECT_EQ(BuildReportHtml(in).status().code(), absl::StatusCode::kFailedPrecondition);
  in = MakeInput(1);
  in.result.set_name("robots/hand/calibrations/other");
  EXPECT_EQ(BuildReportHtml(in).status().code(), absl::StatusCode::kInvalidArgument);
  in = MakeInput(1);
  in.plotted_session = "robots/hand/sessions/nope";
  absl::Status status = BuildReportHtml(in).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(status.message(), HasSubstr("nope"));
  EXPECT_THAT(status.message(), HasSubstr(kTracking));
}

TEST(BuildReportHtmlTest, WorksWithoutAnglesOrSamples) {
  ReportInput in = MakeInput(1);
  in.result.clear_angles();
  in.plotted_session.clear();
  in.sensors = {};
  in.sensors_note = "--no-samples: the sensor samples were not read.";
  absl::StatusOr<std::string> html = BuildReportHtml(in);
  ASSERT_TRUE(html.ok()) << html.status();
  EXPECT_THAT(*html, HasSubstr("The result carries no per-frame angles"));
  EXPECT_THAT(*html, HasSubstr("--no-samples"));
  EXPECT_EQ(Count(*html, ">no angles or sensor samples for this joint</text>"), 3);
}

// A 10-minute session at 480 Hz (1 kHz sensors) of 24 joints stays small:
// each line is thinned to at most 3 points per horizontal pixel.
TEST(BuildReportHtmlTest, TenMinuteSessionGivesASmallFile) {
  absl::StatusOr<std::string> html = BuildReportHtml(MakeInput(600, 480, 21));
  ASSERT_TRUE(html.ok()) << html.status();
  std::printf("10-minute 480 Hz session, 24 joints: %zu bytes\n", html->size());
  EXPECT_LT(html->size(), 3u << 20);
  EXPECT_EQ(Count(*html, "class=\"chart time\""), 24);
}

}  // namespace
}  // namespace calib::report
