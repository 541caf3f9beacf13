#include "client/report/report_html.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <limits>
#include <map>
#include <optional>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/time/time.h"
#include "calib/pipeline/stage_proto.h"
#include "client/report/joint_accuracy.h"
#include "client/report/joint_series.h"
#include "client/report/report_sections.h"
#include "client/report/svg_plot.h"

namespace calib::report {
namespace {

using calib::v1::CalibrationResult;
using calib::v1::JointResult;
using internal::AppendCell;
using internal::Anchor;
using internal::E;
using internal::kChartH;
using internal::kManualColor;
using internal::kNewColor;
using internal::LastSegment;
using internal::Mm;
using internal::WarningCount;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr char kEstimateColor[] = "#555";
constexpr char kDataColor[] = "#444";
constexpr char kBandColor[] = "#e4edf8";
// Chart sizes (px at 1:1; the page scales them to its grid cells).
constexpr int kTimeChartW = 600, kCurveChartW = 400;
// Largest |parameters - curve_points| accepted as the same curve.
constexpr double kCurvePointsToleranceDeg = 1e-3;
// Plot-area width of the time chart, for the downsampling bins.
constexpr int kTimeBuckets = kTimeChartW - 70;

constexpr char kStyle[] = R"css(
body{font:14px/1.45 sans-serif;margin:0;color:#222;background:#f6f7f9}
main{max-width:1320px;margin:0 auto;padding:12px 20px 40px}
h1{font-size:22px;margin:6px 0 2px}h2{font-size:18px;margin:26px 0 8px;border-bottom:1px solid #ccd}
h3{font-size:15px;margin:0 0 4px}
.sub{color:#555;margin:0 0 10px}
dl.meta{display:grid;grid-template-columns:max-content 1fr max-content 1fr;gap:2px 14px;margin:8px 0}
dl.meta dt{color:#555}dl.meta dd{margin:0}
table{border-collapse:collapse;font-size:13px;background:#fff}
th,td{padding:3px 8px;border-bottom:1px solid #e4e4e4;text-align:right;vertical-align:top;white-space:nowrap}
th{background:#eef0f4}th.l,td.l{text-align:left}
.joint{background:#fff;border:1px solid #d8dbe2;border-radius:4px;padding:8px 10px;margin:10px 0}
.figures{color:#444;font-size:13px;margin:0 0 4px}
.charts{display:grid;grid-template-columns:3fr 2fr 2fr;gap:8px}
.pair{display:grid;grid-template-columns:minmax(0,1fr) auto;gap:16px;align-items:start}
.pair svg.chart{max-width:640px}.pair>div{overflow-x:auto}
.loops{display:grid;grid-template-columns:1fr 1fr;gap:8px;margin-top:8px}
p.verdict{margin:2px 0 4px;font-weight:bold}
svg.chart{width:100%;height:auto;display:block;background:#fff}
.kept{background:#fff6e0;border-left:3px solid #e0a000;padding:3px 8px;margin:4px 0}
.bad{color:#b00020}.ok{color:#1b7f3b}
ul.warnings{margin:2px 0 4px;padding-left:20px;color:#8a5300;font-size:13px}
.note{color:#666;font-size:13px}
footer{color:#777;font-size:12px;margin-top:30px}
@media (max-width:1000px){.charts,.pair,.loops{grid-template-columns:1fr}dl.meta{grid-template-columns:max-content 1fr}}
)css";

// How to read the summary: the thresholds are VerdictThresholds' defaults
// (joint_accuracy.h says why).
constexpr char kVerdictNote[] =
    "<p class=\"note\" id=\"verdicts\">How good each new calibration is: the 1σ band is the "
    "engine's own 1-sigma uncertainty of the new curve's angle over the raw range the data "
    "covered (drawn around the new curve on each joint's plots). \"manual − new\" is "
    "|manual − new| / σ at the band's points where the manual table also covers the range, "
    "as an RMS (and its maximum on the joint's card). Verdict: at 3σ RMS or more, "
    "<b>new calibration recommended</b> (on simulated sessions the new curve's true RMS error "
    "stays within 2σ for about 92% of the joints, so the manual table's difference is not the "
    "new curve's own error); below 2σ, <b>no measurable difference</b>; in between, "
    "<b>marginal</b>; a band wider than 1 deg RMS is too loose to judge a table: "
    "<b>recalibrate with more range</b>. The verdicts use nothing but the result. "
    "The marker-estimate scatter on each joint's card (the RMS of the per-frame marker "
    "estimates about the new curve) is not the calibration's accuracy: it is mostly the noise "
    "of the per-frame estimates, largest on the J1/J2 joints, whose middle and distal links are "
    "only 2-3 cm long, so a millimetre of marker error is degrees of angle; the curve is fitted "
    "to thousands of these estimates and its error is the band's, not the scatter's.</p>";


std::string Deg(double deg) { return absl::StrFormat("%.3f", deg); }
std::string Percent(double f) { return absl::StrFormat("%.0f%%", std::floor(f * 100 + 1e-9)); }

std::string Time(const google::protobuf::Timestamp& t) {
  if (t.seconds() == 0 && t.nanos() == 0) return "-";
  return absl::FormatTime("%Y-%m-%d %H:%M:%S UTC", absl::FromUnixSeconds(t.seconds()),
                          absl::UTCTimeZone());
}

// "weak_zero: markers cannot..." -> "weak_zero".
std::string WarningTag(absl::string_view warning) {
  const size_t colon = warning.find(':');
  return std::string(colon == absl::string_view::npos || colon > 24 ? "warning"
                                                                    : warning.substr(0, colon));
}

std::string KeptReason(v1::JointStatus status) {
  switch (status) {
    case v1::JOINT_NOT_REQUESTED:
      return "it was not among the joints requested";
    case v1::JOINT_NO_SENSOR_STREAM:
      return "the sessions carry no sensor stream for it";
    case v1::JOINT_UNOBSERVED:
      return "no frame gave a valid marker estimate of its angle";
    case v1::JOINT_FIT_FAILED:
      return "its sensor fit failed";
    default:
      return absl::StrCat("status \"", pipeline::JointStatusProtoName(status), "\"");
  }
}

// Everything known about one joint, prepared before any HTML is written.
struct JointView {
  const JointResult* result = nullptr;
  JointCalibrations calibrations;
  JointAccuracy accuracy;
  std::vector<std::string> problems;  // shown on the joint's card
};


void AppendHeader(std::string& out, const ReportInput& in, const std::string& session,
                  const std::vector<JointView>& joints) {
  const calib::v1::Calibration& c = in.calibration;
  const CalibrationResult& r = in.result;
  const calib::v1::CalibrationSummary& s = c.summary();
  absl::StrAppend(&out, "<header><h1>Calibration report: ", E(LastSegment(c.name())), "</h1>",
                  "<p class=\"sub\">", E(c.name()), "</p><dl class=\"meta\">");
  auto item = [&out](absl::string_view term, absl::string_view value) {
    absl::StrAppend(&out, "<dt>", E(term), "</dt><dd>", value, "</dd>");
  };
  std::string robot = E(in.robot.name().empty() ? LastSegment(c.name()) : in.robot.name());
  if (!in.robot.display_name().empty()) {
    absl::StrAppend(&robot, " (", E(in.robot.display_name()), ")");
  }
  if (!in.robot.builtin_model().empty()) {
    absl::StrAppend(&robot, ", built-in model ", E(in.robot.builtin_model()));
  }
  item("robot", robot);
  item("state", absl::StrCat("<span class=\"ok\">",
                             E(calib::v1::Calibration::State_Name(c.state())), "</span>"));
  item("created", E(Time(c.create_time())));
  std::string finished = E(Time(c.finish_time()));
  if (c.start_time().seconds() > 0 && c.finish_time().seconds() > 0) {
    absl::StrAppend(&finished, absl::StrFormat(" (ran %d s)", c.finish_time().seconds() -
                                                                  c.start_time().seconds()));
  }
  item("finished", finished);
  std::vector<std::string> sessions;
  for (const std::string& name : c.sessions()) sessions.push_back(E(LastSegment(name)));
  item("sessions", absl::StrJoin(sessions, ", "));
  item("plotted over time", session.empty() ? "none" : E(LastSegment(session)));
  item("clock offset (sensor − mocap)",
       absl::StrFormat("%.2f ms (%s)", r.clock_offset_s() * 1e3,
                       r.clock_offset_estimated() ? "estimated" : "given"));
  item("marker residual",
       absl::StrCat(Mm(r.residual_rms_m()), " mm RMS over ", r.markers_size(), " markers"));
  item("joints", absl::StrFormat("%d calibrated, %d kept manual", s.joints_calibrated(),
                                 s.joints_kept_manual()));
  std::map<Verdict, int> verdicts;
  for (const JointView& v : joints) {
    if (v.accuracy.verdict != Verdict::kNotFitted) ++verdicts[v.accuracy.verdict];
  }
  std::vector<std::string> tally;
  for (const auto& [verdict, count] : verdicts) {
    std::string name = VerdictName(verdict);
    std::replace(name.begin(), name.end(), '_', ' ');
    tally.push_back(absl::StrCat(count, " ", name));
  }
  item("verdicts", absl::StrCat("<a href=\"#verdicts\">",
                                tally.empty() ? "none" : absl::StrJoin(tally, ", "), "</a>"));
  item("loop test mean", r.loop_test_size() == 0
                             ? std::string("no loop-closure session")
                             : absl::StrCat(Mm(s.loop_mean_manual_m()), " mm manual → ",
                                            Mm(s.loop_mean_new_m()), " mm new"));
  item("warnings", absl::StrCat("<a href=\"#warnings\">", WarningCount(r), "</a>: ",
                                r.warnings_size(), " general, ", WarningCount(r) - r.warnings_size(),
                                " on joints"));
  absl::StrAppend(&out, "</dl></header>");
}

void AppendSummary(std::string& out, const std::vector<JointView>& joints) {
  absl::StrAppend(&out,
                  "<section id=\"summary\"><h2>Joints</h2><table class=\"summary\"><tr>"
                  "<th class=\"l\">joint</th><th class=\"l\">kind</th><th class=\"l\">status</th>"
                  "<th>1σ band (deg RMS)</th><th>manual − new (σ RMS)</th>"
                  "<th class=\"l\">verdict</th><th>samples</th><th>coverage</th>"
                  "<th>max change vs manual (deg)</th><th class=\"l\">warnings</th></tr>");
  for (const JointView& v : joints) {
    const JointResult& j = *v.result;
    const bool fitted = j.joint_status() == v1::JOINT_OK;
    std::vector<std::string> tags;
    for (const std::string& w : j.warnings()) tags.push_back(E(WarningTag(w)));
    absl::StrAppend(&out, "<tr><td class=\"l\"><a href=\"#", Anchor(j.joint()), "\">", E(j.joint()),
                    "</a></td>");
    AppendCell(out, E(calib::v1::SensorKind_Name(j.kind())), true);
    AppendCell(out,
               absl::StrCat(fitted ? "<span class=\"ok\">ok</span>"
                                   : E(pipeline::JointStatusProtoName(j.joint_status())),
                            j.loop_corrected() ? " (loop)" : ""),
               true);
    AppendCell(out, fitted && j.sigma_band_size() > 0 ? Deg(j.sigma_rms_deg()) : "-");
    AppendCell(out, std::isfinite(v.accuracy.z_rms) ? absl::StrFormat("%.1f", v.accuracy.z_rms)
                                                     : "-");
    AppendCell(out, E(v.accuracy.text), true);
    AppendCell(out, absl::StrCat(j.samples()));
    AppendCell(out, j.samples() > 0 ? Percent(j.covered_range_fraction()) : "-");
    AppendCell(out, fitted ? Deg(j.max_change_vs_manual_deg()) : "-");
    AppendCell(out, tags.empty() ? "" : absl::StrJoin(tags, ", "), true);
    absl::StrAppend(&out, "</tr>");
  }
  absl::StrAppend(&out, "</table>", kVerdictNote, "</section>");
}

// The raw range of a joint's curve plots: the covered range and the data
// points, padded; else the manual table's range.
std::pair<double, double> CurveRange(const JointView& v) {
  const JointResult& j = *v.result;
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  if (j.raw_max() > j.raw_min()) {
    lo = j.raw_min();
    hi = j.raw_max();
  }
  for (const calib::v1::CalibrationPoint& p : j.fit_samples()) {
    lo = std::min(lo, p.raw());
    hi = std::max(hi, p.raw());
  }
  if (!(hi > lo) && v.calibrations.manual) {
    lo = v.calibrations.manual->raw_min();
    hi = v.calibrations.manual->raw_max();
  }
  if (!(hi > lo)) return {0, 4095};
  const double pad = std::max(10.0, 0.06 * (hi - lo));
  return {lo - pad, hi + pad};
}

// The new calibration over [lo, hi]: solid inside the covered raw range,
// dashed (extrapolated) outside it. `minus_manual` plots new - manual.
void AddNewCurve(LineChart& chart, const JointView& v, double lo, double hi, bool minus_manual) {
  const fit::FittedCurve& fresh = *v.calibrations.fresh;
  const JointResult& j = *v.result;
  const bool has_range = j.raw_max() > j.raw_min();
  Series inside = Line(minus_manual ? "new − manual" : "new", {}, {}, kNewColor, 2);
  Series outside = Line("", {}, {}, kNewColor, 1.5);
  outside.dashed = true;
  constexpr int kPoints = 160;
  std::vector<double> xs;
  for (int i = 0; i <= kPoints; ++i) xs.push_back(lo + (hi - lo) * i / kPoints);
  // The range's ends belong to both series, so the line has no hole there.
  for (double end : {j.raw_min(), j.raw_max()}) {
    if (has_range && end > lo && end < hi) xs.push_back(end);
  }
  std::sort(xs.begin(), xs.end());
  for (double raw : xs) {
    double y = fresh.AngleDegFromRaw(raw);
    if (minus_manual) y -= v.calibrations.manual->AngleDegFromRaw(raw);
    const bool in = !has_range || (raw >= j.raw_min() && raw <= j.raw_max());
    const bool out = has_range && (raw <= j.raw_min() || raw >= j.raw_max());
    inside.x.push_back(raw);
    inside.y.push_back(in ? y : kNaN);
    outside.x.push_back(raw);
    outside.y.push_back(out ? y : kNaN);
  }
  chart.series.push_back(std::move(outside));
  chart.series.push_back(std::move(inside));
}

// The new curve's 1-sigma band (minus the manual table for the difference
// plot), sampled between the band's points so a curved fit stays inside it.
void AddSigmaBand(LineChart& chart, const JointView& v, bool minus_manual) {
  const JointResult& j = *v.result;
  if (j.sigma_band_size() < 2 || !v.calibrations.fresh) return;
  if (minus_manual && !v.calibrations.manual) return;
  constexpr int kSteps = 4;  // per band interval
  YBand band;
  band.label = "new ± 1σ";
  band.color = kNewColor;
  band.opacity = 0.22;
  auto add = [&](double raw) {
    double y = v.calibrations.fresh->AngleDegFromRaw(raw);
    if (minus_manual) y -= v.calibrations.manual->AngleDegFromRaw(raw);
    const double sigma = SigmaAtRaw(j, raw);
    band.x.push_back(raw);
    band.y_lo.push_back(y - sigma);
    band.y_hi.push_back(y + sigma);
  };
  for (int i = 0; i + 1 < j.sigma_band_size(); ++i) {
    const double r0 = j.sigma_band(i).raw(), r1 = j.sigma_band(i + 1).raw();
    for (int s = 0; s < kSteps; ++s) add(r0 + (r1 - r0) * s / kSteps);
  }
  add(j.sigma_band(j.sigma_band_size() - 1).raw());
  chart.areas.push_back(std::move(band));
}

std::string CurveChart(const JointView& v, bool difference) {
  const JointResult& j = *v.result;
  const auto [lo, hi] = CurveRange(v);
  LineChart chart;
  chart.width_px = kCurveChartW;
  chart.height_px = kChartH;
  chart.css_class = difference ? "difference" : "curve";
  chart.title = difference ? absl::StrCat(j.joint(), ": difference from manual")
                           : absl::StrCat(j.joint(), ": calibration curve");
  chart.x = Axis("raw sensor value", "counts", lo, hi);
  chart.y = difference ? Axis("difference", "deg") : Axis("angle", "deg");
  if (j.raw_max() > j.raw_min()) {
    chart.bands.push_back({j.raw_min(), j.raw_max(), "covered range", kBandColor});
  }
  const std::optional<fit::PiecewiseLinearCalibration>& manual = v.calibrations.manual;
  Series data = Dots(difference ? "data − manual" : "data points", {}, {}, kDataColor, 3, 0.45);
  for (const calib::v1::CalibrationPoint& p : j.fit_samples()) {
    if (difference && !manual) break;
    data.x.push_back(p.raw());
    data.y.push_back(difference ? p.angle_deg() - manual->AngleDegFromRaw(p.raw()) : p.angle_deg());
  }
  if (!data.x.empty()) chart.series.push_back(std::move(data));
  AddSigmaBand(chart, v, difference);
  if (difference) {
    chart.y_reference = 0;
    if (manual && v.calibrations.fresh) AddNewCurve(chart, v, lo, hi, true);
    chart.empty_text = manual ? "no new calibration and no data points" : "no manual table";
    return RenderLineChart(chart);
  }
  if (manual) {
    // The exact polyline: the ends and every table point in between.
    Series line = Line("manual", {}, {}, kManualColor, 2);
    std::vector<double> xs = {lo, hi};
    for (const CalibrationPoint& p : manual->points()) {
      if (p.raw > lo && p.raw < hi) xs.push_back(p.raw);
    }
    std::sort(xs.begin(), xs.end());
    for (double x : xs) {
      line.x.push_back(x);
      line.y.push_back(manual->AngleDegFromRaw(x));
    }
    chart.series.push_back(std::move(line));
  }
  if (v.calibrations.fresh) AddNewCurve(chart, v, lo, hi, false);
  return RenderLineChart(chart);
}

std::string TimeChart(const JointView& v, const SessionTimeSeries* series,
                      const std::string& session) {
  LineChart chart;
  chart.width_px = kTimeChartW;
  chart.height_px = kChartH;
  chart.css_class = "time";
  chart.title = absl::StrCat(v.result->joint(), ": angle over time",
                             session.empty() ? "" : absl::StrCat(" (", LastSegment(session), ")"));
  chart.x = Axis("time on the mocap clock", "s", 0.0);
  chart.y = Axis("angle", "deg");
  chart.empty_text = "no angles or sensor samples for this joint";
  if (series != nullptr) {
    chart.x.max = std::max(series->span_s, 1e-3);
    auto it = series->joints.find(v.result->joint());
    if (it != series->joints.end()) {
      const JointTimeSeries& s = it->second;
      chart.series.push_back(
          Line("marker estimate", s.estimate.x, s.estimate.y, kEstimateColor, 1));
      if (!s.manual.x.empty()) {
        chart.series.push_back(Line("manual", s.manual.x, s.manual.y, kManualColor, 1.3));
      }
      if (!s.fresh.x.empty()) {
        chart.series.push_back(Line("new", s.fresh.x, s.fresh.y, kNewColor, 1.3));
      }
    }
  }
  return RenderLineChart(chart);
}

// "; curve 1-sigma ... " from the band (calib/pipeline/uncertainty.h), or
// nothing when the result has none (its warning says why).
std::string SigmaBandSentence(const JointResult& j) {
  if (j.sigma_band_size() == 0) return "";
  double lo = INFINITY, hi = 0;
  for (const calib::v1::SigmaPoint& p : j.sigma_band()) {
    lo = std::min(lo, p.sigma_deg());
    hi = std::max(hi, p.sigma_deg());
  }
  return absl::StrFormat("; curve 1-sigma %.3f deg RMS (%.3f..%.3f over the raw range)",
                         j.sigma_rms_deg(), lo, hi);
}

void AppendJoint(std::string& out, const JointView& v, const SessionTimeSeries* series,
                 const std::string& session) {
  const JointResult& j = *v.result;
  const bool fitted = j.joint_status() == v1::JOINT_OK;
  absl::StrAppend(&out, "<section class=\"joint\" id=\"", Anchor(j.joint()), "\" data-joint=\"",
                  E(j.joint()), "\"><h3>", E(j.joint()), " · ",
                  E(calib::v1::SensorKind_Name(j.kind())), " · ",
                  fitted ? "<span class=\"ok\">calibrated</span>" : "kept manual",
                  j.loop_corrected() ? " (corrected by loop closure)" : "", "</h3>");
  if (fitted) {
    const JointAccuracy& a = v.accuracy;
    absl::StrAppend(
        &out, "<p class=\"verdict\" data-verdict=\"", VerdictName(a.verdict), "\">Verdict: ",
        E(a.text),
        std::isfinite(a.z_rms)
            ? absl::StrFormat(" <span class=\"note\">(|manual − new| / σ over raw %.0f..%.0f, "
                              "%d band points)</span>",
                              a.shared_raw_min, a.shared_raw_max, a.points)
            : "",
        "</p>");
    absl::StrAppend(
        &out, "<p class=\"figures\">",
        absl::StrFormat("covers %s of the joint range (raw %.0f..%.0f) with %d samples; largest "
                        "change vs manual %.3f deg; zero 1-sigma %.3f deg (site priors alone "
                        "%.3f); raw outside the manual table %s",
                        Percent(j.covered_range_fraction()), j.raw_min(), j.raw_max(), j.samples(),
                        j.max_change_vs_manual_deg(), j.zero_sigma_deg(), j.zero_gauge_sigma_deg(),
                        Percent(j.raw_outside_table_fraction())),
        SigmaBandSentence(j),
        absl::StrFormat("; marker-estimate scatter about the curve %.3f deg RMS (the per-frame "
                        "estimates' noise, <a href=\"#verdicts\">not the curve's error</a>)",
                        j.residual_rms_deg()),
        j.correction_offset_rad() != 0 || j.correction_gain() != 1
            ? absl::StrFormat("; correction on top of the fit%s: %+.3f deg, gain %.4f",
                              j.loop_corrected() ? " (with loop closure)" : "",
                              j.correction_offset_rad() * 180 / M_PI, j.correction_gain())
            : "",
        "</p>");
  } else {
    absl::StrAppend(
        &out, "<p class=\"kept\">Kept its manual calibration: ", E(KeptReason(j.joint_status())),
        j.message().empty() ? "" : " (", E(j.message()), j.message().empty() ? "" : ")", ".</p>");
  }
  if (j.warnings_size() > 0 || !v.problems.empty()) {
    absl::StrAppend(&out, "<ul class=\"warnings\">");
    for (const std::string& w : j.warnings()) absl::StrAppend(&out, "<li>", E(w), "</li>");
    for (const std::string& p : v.problems) {
      absl::StrAppend(&out, "<li class=\"bad\">", E(p), "</li>");
    }
    absl::StrAppend(&out, "</ul>");
  }
  absl::StrAppend(&out, "<div class=\"charts\">", TimeChart(v, series, session),
                  CurveChart(v, false), CurveChart(v, true), "</div></section>");
}

}  // namespace

absl::StatusOr<std::string> BuildReportHtml(const ReportInput& in) {
  const calib::v1::Calibration& c = in.calibration;
  const CalibrationResult& r = in.result;
  if (c.state() != calib::v1::Calibration::SUCCEEDED) {
    return absl::FailedPreconditionError(
        absl::StrCat(c.name(), " is ", calib::v1::Calibration::State_Name(c.state()),
                     ": only a SUCCEEDED calibration has a result to report"));
  }
  if (r.name() != c.name()) {
    return absl::InvalidArgumentError(
        absl::StrCat("the result is of ", r.name(), ", not of ", c.name()));
  }
  const calib::v1::SessionAngles* angles = nullptr;
  for (const calib::v1::SessionAngles& a : r.angles()) {
    if (in.plotted_session.empty() || a.session() == in.plotted_session) {
      angles = &a;
      break;
    }
  }
  if (!in.plotted_session.empty() && angles == nullptr) {
    std::vector<std::string> have;
    for (const calib::v1::SessionAngles& a : r.angles()) have.push_back(a.session());
    return absl::InvalidArgumentError(
        absl::StrCat("session ", in.plotted_session, " has no angles in the result of ", c.name(),
                     " (it has: ", have.empty() ? "none" : absl::StrJoin(have, ", "), ")"));
  }
  const std::string session = angles != nullptr ? angles->session() : "";

  std::map<std::string, const calib::v1::JointSensor*> sensors;
  for (const calib::v1::JointSensor& s : in.robot.config().sensors()) sensors[s.joint()] = &s;
  std::vector<JointView> joints;
  std::map<std::string, JointCalibrations> calibrations;
  for (const JointResult& j : r.joints()) {
    JointView v;
    v.result = &j;
    if (auto it = sensors.find(j.joint()); it != sensors.end()) {
      absl::StatusOr<fit::PiecewiseLinearCalibration> manual = ManualTable(*it->second);
      if (manual.ok()) {
        v.calibrations.manual = *std::move(manual);
      } else {
        v.problems.push_back(std::string(manual.status().message()));
      }
    } else {
      v.problems.push_back(absl::StrCat("joint ", j.joint(), " has no sensor in the config of ",
                                        in.robot.name(), ": no manual table to compare with"));
    }
    if (j.joint_status() == v1::JOINT_OK) {
      absl::StatusOr<fit::FittedCurve> fresh =
          fit::FittedCurveFromProto(j, absl::StrCat("joint ", j.joint()));
      if (fresh.ok()) {
        // The server samples the same calibration into curve_points: a
        // disagreement means the parameters are read differently here.
        double worst = 0;
        for (const calib::v1::CalibrationPoint& p : j.curve_points()) {
          worst = std::max(worst, std::abs(fresh->AngleDegFromRaw(p.raw()) - p.angle_deg()));
        }
        if (!(worst <= kCurvePointsToleranceDeg)) {
          v.problems.push_back(absl::StrFormat(
              "joint %s: the curve's parameters and its curve_points differ by up to %.3g deg",
              j.joint(), worst));
        }
        v.calibrations.fresh = *std::move(fresh);
      } else {
        v.problems.push_back(std::string(fresh.status().message()));
      }
    }
    v.accuracy = AssessJoint(j, v.calibrations.manual ? &*v.calibrations.manual : nullptr,
                             v.calibrations.fresh ? &*v.calibrations.fresh : nullptr);
    calibrations[j.joint()] = v.calibrations;
    joints.push_back(std::move(v));
  }

  std::optional<SessionTimeSeries> series;
  if (angles != nullptr || !in.sensors.timestamps_s.empty()) {
    TimeSeriesOptions options;
    options.clock_offset_s = r.clock_offset_s();
    options.buckets = kTimeBuckets;
    absl::StatusOr<SessionTimeSeries> s =
        JointTimeSeriesFor(angles != nullptr ? *angles : calib::v1::SessionAngles(), in.sensors,
                           calibrations, options);
    if (!s.ok()) return s.status();
    series = *std::move(s);
  }

  std::string out;
  out.reserve(1 << 20);
  // default-src 'none': the browser fetches nothing, whatever the page says.
  absl::StrAppend(&out,
                  "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"/>"
                  "<meta http-equiv=\"Content-Security-Policy\" content=\"default-src 'none'; "
                  "style-src 'unsafe-inline'\"/>"
                  "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\"/>"
                  "<title>",
                  E(absl::StrCat("Calibration report: ", c.name())), "</title><style>", kStyle,
                  "</style></head><body><main>");
  AppendHeader(out, in, session, joints);
  AppendSummary(out, joints);
  absl::StrAppend(&out, "<section id=\"joints\"><h2>Per joint</h2><p class=\"note\">");
  if (angles == nullptr) {
    absl::StrAppend(&out,
                    "The result carries no per-frame angles: the time plots show the "
                    "sensor lines only. ");
  }
  if (!in.sensors_note.empty()) absl::StrAppend(&out, E(in.sensors_note), " ");
  absl::StrAppend(&out,
                  "Left: the joint angle over time, from the markers and from the raw sensor "
                  "values through the manual table and the new calibration (sensor samples "
                  "placed on the mocap clock by the clock offset). Middle: the calibration curve "
                  "with the (raw, marker estimate) pairs the sensor fit used (before the "
                  "correction applied after it, listed per joint); the shaded band is the "
                  "raw range the data covered, dashed lines are extrapolated. Right: the same "
                  "relative to the manual table.</p>");
  for (const JointView& v : joints) AppendJoint(out, v, series ? &*series : nullptr, session);
  absl::StrAppend(&out, "</section>");
  internal::AppendLoopTest(out, r);
  internal::AppendMarkers(out, r, in.robot);
  internal::AppendDetails(out, r);
  absl::StrAppend(&out, "<footer>Generated by ", E(in.generator.empty() ? "calib" : in.generator),
                  ". Self-contained: inline SVG and CSS only.</footer></main></body></html>\n");
  return out;
}

}  // namespace calib::report
