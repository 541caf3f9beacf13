// Small SVG chart writer for the calibration report: line/dot charts and
// horizontal grouped bar charts, each a self-contained inline <svg> element
// (no scripts, no external references, no xmlns: it is meant to sit inside an
// HTML page; the markup is well-formed XML all the same).
//
// What every chart gets: a title, axes with "nice" ticks (1, 2, 2.5, 5 x 10^k)
// and grid lines, axis labels with their unit ("time (s)"), a legend of the
// named series, and all text XML-escaped. Data outside the plot area is
// clipped (the plot area is a nested <svg>, which clips without needing ids).
// Coordinates are written with 0.1 px resolution to keep files small.
//
// Contract:
//  - NaN (or infinite) values in a line series break the line: each finite
//    run is drawn as its own sub-path; dots with a non-finite coordinate are
//    skipped. A series' x and y must have the same length (CALIB_CHECK).
//  - Axis ranges come from the finite data (and bands) unless given, widened
//    to whole tick steps; an empty or zero-width range becomes a unit range
//    around the value, so a chart is always drawn. A given end is kept
//    exactly and labelled only if it is a tick (no odd end labels).
//  - Long series should be thinned first with DownsampleMinMax (its min and
//    max per horizontal pixel keep every visible extreme).
//
// Example:
//   LineChart chart;
//   chart.title = "FFJ3 angle";
//   chart.x = Axis("time", "s");
//   chart.y = Axis("angle", "deg");
//   chart.series.push_back(Line("manual", t, deg, "#d95f02"));
//   std::string svg = RenderLineChart(chart);
#ifndef CALIB_CLIENT_REPORT_SVG_PLOT_H_
#define CALIB_CLIENT_REPORT_SVG_PLOT_H_

#include <optional>
#include <string>
#include <vector>

#include "absl/strings/string_view.h"
#include "absl/types/span.h"

namespace calib::report {

// `text` with & < > " ' replaced by XML entities: safe in element content and
// in attribute values (single- or double-quoted), in HTML and XML alike.
std::string EscapeXml(absl::string_view text);

// Tick positions for an axis over [lo, hi]: the step is 1, 2, 2.5 or 5 times a
// power of ten, chosen so that about `target_count` (>= 2) steps span the
// range; `values` are the multiples of the step from floor(lo / step) to
// ceil(hi / step), so they cover [lo, hi] (first <= lo, last >= hi).
// A non-finite or empty range (lo >= hi) is widened first (WidenRange).
struct Ticks {
  double step = 1;
  std::vector<double> values;
};
Ticks NiceTicks(double lo, double hi, int target_count = 5);

// A degenerate range made drawable: lo == hi becomes lo -/+ max(1, |lo|/10);
// a non-finite end becomes 0 / 1; lo > hi is swapped.
void WidenRange(double& lo, double& hi);

// A tick label: as many decimals as `step` needs (step 0.25 -> 2, 5 -> 0),
// never "-0".
std::string FormatTick(double value, double step);

// A series thinned for plotting: x is split into `buckets` equal bins over
// [x_min, x_max]; each bin keeps its lowest and highest finite points (in
// their original order, one when they coincide), so peaks survive. A run of
// NaN y between two finite points farther apart in x than one bin becomes
// one NaN point (a gap in the line); shorter NaN runs are dropped (a gap
// narrower than a bin is invisible, and sporadic NaNs would otherwise undo
// the thinning). Points with non-finite x or outside [x_min, x_max] are
// dropped. Input with at most 2 * buckets points is returned unchanged. x
// must be non-decreasing (CALIB_CHECK on the sizes only).
struct XySeries {
  std::vector<double> x;
  std::vector<double> y;
};
XySeries DownsampleMinMax(absl::Span<const double> x, absl::Span<const double> y, double x_min,
                          double x_max, int buckets);

struct AxisSpec {
  std::string label;  // "time"
  std::string unit;   // "s"; shown as "time (s)"
  std::optional<double> min;
  std::optional<double> max;
};

// Shorthand: Axis("time", "s"), Axis("raw", "counts", 0, 4095).
AxisSpec Axis(std::string label, std::string unit, std::optional<double> min = std::nullopt,
              std::optional<double> max = std::nullopt);

enum class Mark { kLine, kDots };

struct Series {
  // Legend text; an empty label keeps the series out of the legend.
  std::string label;
  std::vector<double> x;
  std::vector<double> y;
  // CSS colour.
  std::string color = "#1f77b4";
  Mark mark = Mark::kLine;
  // Line width, or dot diameter, in px.
  double width_px = 1.5;
  bool dashed = false;
  double opacity = 1;
};

// Shorthands for the two marks.
Series Line(std::string label, std::vector<double> x, std::vector<double> y, std::string color,
            double width_px = 1.5);
Series Dots(std::string label, std::vector<double> x, std::vector<double> y, std::string color,
            double diameter_px = 3, double opacity = 1);

// A shaded vertical stripe over [x_from, x_to] (e.g. the covered raw range).
struct XBand {
  double x_from = 0;
  double x_to = 0;
  std::string label;  // legend text; empty: none
  std::string color = "#e8eef7";
};

// A shaded area between two lines over x (e.g. a curve's 1-sigma band):
// filled between y_lo and y_hi, drawn under the series and above the
// XBands. x, y_lo and y_hi have the same length (CALIB_CHECK); a point with
// a non-finite value breaks the area like NaN breaks a line. Its finite
// values count towards the y range.
struct YBand {
  std::string label;  // legend text; empty: none
  std::vector<double> x;
  std::vector<double> y_lo;
  std::vector<double> y_hi;
  std::string color = "#1565c0";
  double opacity = 0.2;
};

struct LineChart {
  std::string title;
  AxisSpec x;
  AxisSpec y;
  std::vector<Series> series;
  std::vector<XBand> bands;
  std::vector<YBand> areas;
  // Horizontal reference line (e.g. y = 0 on a difference plot).
  std::optional<double> y_reference;
  // Outer size; the SVG scales with its container (viewBox) and keeps its
  // aspect ratio.
  int width_px = 480;
  int height_px = 260;
  // Extra CSS classes of the <svg> element ("chart" is always there).
  std::string css_class;
  // Shown in the plot area when no series has a finite point.
  std::string empty_text = "no data";
};

std::string RenderLineChart(const LineChart& chart);

// One colour of a grouped bar chart: one value per category (NaN: no bar,
// shown as "n/a").
struct BarGroup {
  std::string label;
  std::string color;
  std::vector<double> values;
};

// Horizontal bars: categories top to bottom, each with one bar per group;
// the value axis (from 0, or below when values are negative) at the bottom.
struct BarChart {
  std::string title;
  std::vector<std::string> categories;
  std::vector<BarGroup> groups;
  AxisSpec value_axis;
  int width_px = 560;
  // Height of one bar; a category is groups * this plus a gap.
  int bar_height_px = 9;
  // Decimals of the value written at each bar's end; < 0: no values.
  int value_decimals = 2;
  std::string css_class;
};

std::string RenderBarChart(const BarChart& chart);

}  // namespace calib::report

#endif  // CALIB_CLIENT_REPORT_SVG_PLOT_H_
