#include "client/report/report_sections.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <limits>
#include <map>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "calib/pipeline/stage_proto.h"
#include "client/report/svg_plot.h"

namespace calib::report::internal {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr int kLoopChartW = 640;

}  // namespace

using calib::v1::CalibrationResult;
using calib::v1::JointResult;

std::string E(absl::string_view text) { return EscapeXml(text); }

std::string Mm(double metres) { return absl::StrFormat("%.2f", metres * 1e3); }

std::string LastSegment(absl::string_view name) {
  const size_t slash = name.rfind('/');
  return std::string(slash == absl::string_view::npos ? name : name.substr(slash + 1));
}

// An id attribute for a joint's section: letters, digits, '-', '_'.
std::string Anchor(absl::string_view joint) {
  std::string id = "joint-";
  for (char c : joint) id += std::isalnum(static_cast<unsigned char>(c)) || c == '-' ? c : '_';
  return id;
}


void AppendCell(std::string& out, absl::string_view text, bool left) {
  absl::StrAppend(&out, left ? "<td class=\"l\">" : "<td>", text, "</td>");
}

// The result's warnings and its joints', as the header counts and the
// Warnings section lists them.
int WarningCount(const CalibrationResult& r) {
  int n = r.warnings_size();
  for (const JointResult& j : r.joints()) n += j.warnings_size();
  return n;
}


namespace {

// One loop pair's contact error over time, manual vs new (paper IV-A's
// figure), from the result's decimated series.
std::string LoopTimeChart(const calib::v1::LoopTestResult& l) {
  LineChart chart;
  chart.width_px = kLoopChartW;
  chart.height_px = kChartH;
  chart.css_class = "loop-time";
  chart.title = absl::StrCat(l.thumb(), "–", l.finger(), ": contact error over time (",
                             LastSegment(l.session()), ")");
  chart.x = Axis("time since the first frame", "s", 0.0);
  chart.y = Axis("contact error", "mm", 0.0);
  chart.empty_text = "no time series in this result (computed before calibd recorded one)";
  const auto& t = l.time_s();
  Series manual = Line("manual", {}, {}, kManualColor, 1.3);
  Series fresh = Line("new", {}, {}, kNewColor, 1.3);
  const bool has_manual = l.manual_error_m_size() == t.size();
  for (int i = 0; i < t.size(); ++i) {
    const double x = t[i] - t[0];
    if (has_manual) {
      manual.x.push_back(x);
      manual.y.push_back(l.manual_error_m(i) * 1e3);
    }
    if (i < l.calibrated_error_m_size()) {
      fresh.x.push_back(x);
      fresh.y.push_back(l.calibrated_error_m(i) * 1e3);
    }
  }
  if (!manual.x.empty()) chart.series.push_back(std::move(manual));
  if (!fresh.x.empty()) chart.series.push_back(std::move(fresh));
  return RenderLineChart(chart);
}

}  // namespace

void AppendLoopTest(std::string& out, const CalibrationResult& r) {
  absl::StrAppend(&out, "<section id=\"loop-test\"><h2>Fingertip loop test</h2>");
  if (r.loop_test_size() == 0) {
    absl::StrAppend(&out, "<p class=\"note\">No loop-closure session took part.</p></section>");
    return;
  }
  BarChart chart;
  chart.title = "fingertip contact error per finger pair";
  chart.value_axis = Axis("contact error", "mm");
  chart.width_px = 620;
  chart.css_class = "loop";
  BarGroup manual_mean{"manual mean", kManualColor, {}}, new_mean{"new mean", kNewColor, {}};
  BarGroup manual_p95{"manual p95", "#f4c38c", {}}, new_p95{"new p95", "#93b9e6", {}};
  std::string table =
      "<table class=\"loop\"><tr><th class=\"l\">session</th><th class=\"l\">tips</th>"
      "<th class=\"l\">tables</th><th>frames</th><th>mean</th><th>median</th><th>p95</th>"
      "<th>max (mm)</th></tr>";
  for (const calib::v1::LoopTestResult& l : r.loop_test()) {
    const std::string pair = absl::StrCat(l.thumb(), "–", l.finger());
    chart.categories.push_back(absl::StrCat(pair, " (", LastSegment(l.session()), ")"));
    // A manual side without frames was not computed.
    const bool has_manual = l.manual().frames() > 0;
    manual_mean.values.push_back(has_manual ? l.manual().mean_m() * 1e3 : kNaN);
    manual_p95.values.push_back(has_manual ? l.manual().p95_m() * 1e3 : kNaN);
    new_mean.values.push_back(l.calibrated().mean_m() * 1e3);
    new_p95.values.push_back(l.calibrated().p95_m() * 1e3);
    for (int side = 0; side < 2; ++side) {
      const calib::v1::LoopTestStats& s = side == 0 ? l.manual() : l.calibrated();
      if (side == 0 && !has_manual) continue;
      absl::StrAppend(&table, "<tr data-pair=\"", E(pair), "\">");
      AppendCell(table, E(LastSegment(l.session())), true);
      AppendCell(table, E(pair), true);
      AppendCell(table, side == 0 ? "manual" : "new", true);
      AppendCell(table, absl::StrCat(s.frames()));
      for (double m : {s.mean_m(), s.median_m(), s.p95_m(), s.max_m()}) AppendCell(table, Mm(m));
      absl::StrAppend(&table, "</tr>");
    }
  }
  chart.groups = {manual_mean, new_mean, manual_p95, new_p95};
  absl::StrAppend(&out, "<div class=\"pair\">", RenderBarChart(chart), "<div>", table,
                  "</table></div></div><div class=\"loops\">");
  for (const calib::v1::LoopTestResult& l : r.loop_test()) {
    absl::StrAppend(&out, LoopTimeChart(l));
  }
  absl::StrAppend(
      &out,
      "</div><p class=\"note\">Contact error: how far the two fingertips held together are "
      "from touching, replayed through the model with the manual tables and with the new "
      "calibration (paper IV-A); over time at up to 400 evenly spaced frames of each "
      "session.</p></section>");
}

void AppendMarkers(std::string& out, const CalibrationResult& r, const calib::v1::Robot& robot) {
  absl::StrAppend(&out, "<section id=\"markers\"><h2>Markers</h2>");
  if (r.markers_size() == 0) {
    absl::StrAppend(&out, "<p class=\"note\">No markers in the result.</p></section>");
    return;
  }
  std::map<std::string, std::string> bodies;
  for (const calib::v1::Marker& m : robot.config().markers()) {
    bodies[m.id()] = m.body().empty() ? absl::StrCat(m.extension(), " (extension)") : m.body();
  }
  BarChart chart;
  chart.title = "marker residual and site shift";
  chart.value_axis = Axis("distance", "mm");
  chart.width_px = 560;
  chart.bar_height_px = 8;
  chart.css_class = "markers";
  BarGroup residual{"residual RMS", "#6a51a3", {}},
      shift{"site shift (identified − measured)", "#41ab5d", {}};
  std::string table =
      "<table class=\"markers\"><tr><th class=\"l\">marker</th><th class=\"l\">body</th>"
      "<th>visible</th><th>outliers</th><th>measured (mm)</th><th>identified (mm)</th>"
      "<th>shift (mm)</th></tr>";
  auto xyz = [](const google::protobuf::RepeatedField<double>& v) {
    if (v.size() != 3) return std::string("-");
    // Values that round to zero print unsigned (no "-0.0").
    auto mm = [](double m) { return std::abs(m) < 5e-5 ? 0.0 : m * 1e3; };
    return absl::StrFormat("%.1f, %.1f, %.1f", mm(v[0]), mm(v[1]), mm(v[2]));
  };
  for (const calib::v1::MarkerResult& m : r.markers()) {
    chart.categories.push_back(m.id());
    residual.values.push_back(m.visible_samples() > 0 ? m.residual_rms_m() * 1e3 : kNaN);
    shift.values.push_back(m.shift_m() * 1e3);
    absl::StrAppend(&table, "<tr>");
    AppendCell(table, E(m.id()), true);
    AppendCell(table, E(bodies.count(m.id()) ? bodies[m.id()] : "?"), true);
    AppendCell(table, absl::StrCat(m.visible_samples()));
    AppendCell(table, absl::StrCat(m.outlier_samples()));
    AppendCell(table, xyz(m.measured_m()));
    AppendCell(table, xyz(m.identified_m()));
    AppendCell(table, Mm(m.shift_m()));
    absl::StrAppend(&table, "</tr>");
  }
  chart.groups = {residual, shift};
  absl::StrAppend(
      &out, "<div class=\"pair\">", RenderBarChart(chart), "<div>", table,
      "</table></div></div><p class=\"note\">Positions in each marker's body frame; the residual "
      "is the RMS distance between the tracked marker and its identified site over "
      "the visible frames.</p></section>");
}

// Every warning the header counts: the result's, then each joint's.
void AppendDetails(std::string& out, const CalibrationResult& r) {
  absl::StrAppend(&out, "<section id=\"warnings\"><h2>Warnings (", WarningCount(r), ")</h2>");
  if (WarningCount(r) == 0) {
    absl::StrAppend(&out, "<p class=\"note\">None.</p>");
  } else {
    absl::StrAppend(&out, "<ul class=\"warnings\">");
    for (const std::string& w : r.warnings()) absl::StrAppend(&out, "<li>", E(w), "</li>");
    for (const JointResult& j : r.joints()) {
      for (const std::string& w : j.warnings()) {
        absl::StrAppend(&out, "<li><a href=\"#", Anchor(j.joint()), "\">", E(j.joint()),
                        "</a>: ", E(w), "</li>");
      }
    }
    absl::StrAppend(&out, "</ul>");
  }
  absl::StrAppend(&out, "</section><section id=\"details\"><h2>Details</h2>");
  std::vector<std::string> stages;
  for (const v1::StageTime& t : r.stage_times()) {
    stages.push_back(
        absl::StrFormat("%s %.1f s", pipeline::StageProtoName(t.stage()), t.seconds()));
  }
  absl::StrAppend(&out, "<p>Stage times: ", E(absl::StrJoin(stages, "; ")),
                  absl::StrFormat(". Alignment iterations: %d.</p>", r.alignment_iterations()));
  if (r.rotation_size() == 9 && r.translation_m_size() == 3) {
    const auto& R = r.rotation();
    const auto& t = r.translation_m();
    const double angle =
        std::acos(std::clamp((R[0] + R[4] + R[8] - 1) / 2, -1.0, 1.0)) * 180 / M_PI;
    absl::StrAppend(
        &out, absl::StrFormat("<p>Mocap → model transform (x_model = R x_mocap + t): rotation by "
                              "%.2f deg, R = [%.5f %.5f %.5f; %.5f %.5f %.5f; %.5f %.5f %.5f], "
                              "t = [%.2f, %.2f, %.2f] mm.</p>",
                              angle, R[0], R[1], R[2], R[3], R[4], R[5], R[6], R[7], R[8],
                              t[0] * 1e3, t[1] * 1e3, t[2] * 1e3));
  }
  absl::StrAppend(&out, "</section>");
}

}  // namespace calib::report::internal
