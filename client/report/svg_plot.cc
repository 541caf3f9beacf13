#include "client/report/svg_plot.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "calib/check.h"

namespace calib::report {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kTickFontPx = 11;
constexpr double kTitleFontPx = 13;
// Average advance of a character of the 11-12 px sans-serif used, for
// layout (SVG text cannot be measured without a renderer).
constexpr double kCharPx = 6.4;
constexpr double kLegendRowPx = 16;
constexpr const char* kTextColor = "#222";
constexpr const char* kGridColor = "#e3e3e3";
constexpr const char* kAxisColor = "#888";

// Width estimate of `text` in px: UTF-8 continuation bytes do not count.
double TextWidthPx(absl::string_view text, double char_px = kCharPx) {
  int chars = 0;
  for (unsigned char c : text) chars += (c & 0xC0) != 0x80;
  return chars * char_px;
}

// A coordinate rounded to 0.1 px, without a trailing ".0".
std::string Px(double v) {
  const double r = std::round(v * 10) / 10;
  if (r == std::floor(r)) return absl::StrCat(static_cast<int64_t>(r));
  return absl::StrFormat("%.1f", r);
}

std::string AxisTitle(const AxisSpec& axis) {
  return axis.unit.empty() ? axis.label : absl::StrCat(axis.label, " (", axis.unit, ")");
}

// Linear map from data to pixels.
struct Scale {
  double d0, d1, p0, p1;
  double operator()(double v) const { return p0 + (v - d0) * (p1 - p0) / (d1 - d0); }
};

void AppendText(std::string& out, double x, double y, absl::string_view text,
                absl::string_view anchor = "start", absl::string_view extra = "") {
  absl::StrAppend(&out, "<text x=\"", Px(x), "\" y=\"", Px(y), "\"");
  if (anchor != "start") absl::StrAppend(&out, " text-anchor=\"", anchor, "\"");
  if (!extra.empty()) absl::StrAppend(&out, " ", extra);
  absl::StrAppend(&out, ">", EscapeXml(text), "</text>");
}

// SVG path data, compactly: in tenths of a px, a run starts with an absolute
// "M x y" and continues with relative "l dx dy" steps computed from the
// rounded positions (so rounding never accumulates); dots are "h0" strokes
// reached with relative "m" moves. About 7 bytes per point instead of 11.
class PathData {
 public:
  void MoveTo(double x, double y) {
    Command('M');
    x_ = Tenths(x);
    y_ = Tenths(y);
    Number(x_);
    Number(y_);
  }
  void LineTo(double x, double y) {
    if (last_ != 'l') Command('l');
    Step(x, y);
  }
  void Dot(double x, double y) {
    if (d_.empty()) {
      MoveTo(x, y);
    } else {
      Command('m');
      Step(x, y);
    }
    Command('h');
    Number(0);
  }
  // Closes the current run (a filled shape's outline).
  void Close() { Command('z'); }
  const std::string& str() const { return d_; }

 private:
  static int64_t Tenths(double v) { return std::llround(v * 10); }
  void Command(char c) {
    d_ += c;
    last_ = c;
  }
  void Step(double x, double y) {
    const int64_t tx = Tenths(x), ty = Tenths(y);
    Number(tx - x_);
    Number(ty - y_);
    x_ = tx;
    y_ = ty;
  }
  // "12", "1.1", "-.6": a space separates numbers unless a '-' does.
  void Number(int64_t tenths) {
    if (!d_.empty() && d_.back() != last_ && tenths >= 0) d_ += ' ';
    if (tenths < 0) d_ += '-';
    const int64_t a = tenths < 0 ? -tenths : tenths;
    if (a >= 10 || a % 10 == 0) absl::StrAppend(&d_, a / 10);
    if (a % 10 != 0) absl::StrAppend(&d_, ".", a % 10);
  }
  std::string d_;
  char last_ = 0;
  int64_t x_ = 0, y_ = 0;
};

std::string FillOpacity(double opacity) {
  return absl::StrFormat(" fill-opacity=\"%.2f\"", opacity);
}

struct LegendItem {
  std::string label;
  std::string color;
  enum Kind { kLine, kDashed, kDot, kBox } kind;
  double opacity = 1;  // of a box's fill
};

double LegendItemWidth(const LegendItem& item) { return 22 + TextWidthPx(item.label) + 14; }

// Rows needed to lay the items out within `width` px.
int LegendRows(const std::vector<LegendItem>& items, double width) {
  if (items.empty()) return 0;
  int rows = 1;
  double x = 0;
  for (const LegendItem& item : items) {
    const double w = LegendItemWidth(item);
    if (x > 0 && x + w > width) {
      ++rows;
      x = 0;
    }
    x += w;
  }
  return rows;
}

void AppendLegend(std::string& out, const std::vector<LegendItem>& items, double left, double top,
                  double width) {
  if (items.empty()) return;
  absl::StrAppend(&out, "<g class=\"legend\">");
  double x = 0, y = top + kLegendRowPx / 2;
  for (const LegendItem& item : items) {
    const double w = LegendItemWidth(item);
    if (x > 0 && x + w > width) {
      x = 0;
      y += kLegendRowPx;
    }
    const double sx = left + x;
    switch (item.kind) {
      case LegendItem::kLine:
      case LegendItem::kDashed:
        absl::StrAppend(&out, "<path d=\"M", Px(sx), " ", Px(y), "h18\" stroke=\"", item.color,
                        "\" stroke-width=\"2.5\"",
                        item.kind == LegendItem::kDashed ? " stroke-dasharray=\"5 3\"" : "", "/>");
        break;
      case LegendItem::kDot:
        absl::StrAppend(&out, "<circle cx=\"", Px(sx + 9), "\" cy=\"", Px(y), "\" r=\"3\" fill=\"",
                        item.color, "\"/>");
        break;
      case LegendItem::kBox:
        absl::StrAppend(&out, "<rect x=\"", Px(sx), "\" y=\"", Px(y - 5), "\" width=\"18\"",
                        " height=\"10\" fill=\"", item.color, "\"",
                        item.opacity < 1 ? FillOpacity(item.opacity) : "", " stroke=\"#bbb\"/>");
        break;
    }
    AppendText(out, sx + 22, y + 4, item.label);
    x += w;
  }
  absl::StrAppend(&out, "</g>");
}

// A YBand as one path: each finite run is outlined along y_hi forwards and
// back along y_lo, then closed.
void AppendArea(std::string& out, const YBand& a, const Scale& sx, const Scale& sy) {
  PathData path;
  auto finite = [&a](size_t i) {
    return std::isfinite(a.x[i]) && std::isfinite(a.y_lo[i]) && std::isfinite(a.y_hi[i]);
  };
  for (size_t i = 0; i < a.x.size();) {
    if (!finite(i)) {
      ++i;
      continue;
    }
    size_t end = i;
    while (end < a.x.size() && finite(end)) ++end;
    path.MoveTo(sx(a.x[i]), sy(a.y_hi[i]));
    for (size_t k = i + 1; k < end; ++k) path.LineTo(sx(a.x[k]), sy(a.y_hi[k]));
    for (size_t k = end; k-- > i;) path.LineTo(sx(a.x[k]), sy(a.y_lo[k]));
    path.Close();
    i = end;
  }
  if (path.str().empty()) return;
  absl::StrAppend(&out, "<path class=\"area\" d=\"", path.str(), "\" fill=\"", a.color, "\"",
                  FillOpacity(a.opacity), " stroke=\"none\"><title>", EscapeXml(a.label),
                  "</title></path>");
}

void OpenSvg(std::string& out, int width, int height, absl::string_view css_class,
             absl::string_view title) {
  absl::StrAppend(&out, "<svg class=\"chart", css_class.empty() ? "" : " ", EscapeXml(css_class),
                  "\" viewBox=\"0 0 ", width, " ", height, "\" width=\"", width, "\" height=\"",
                  height, "\" role=\"img\" aria-label=\"", EscapeXml(title),
                  "\" font-family=\"sans-serif\" font-size=\"", Px(kTickFontPx), "\" fill=\"",
                  kTextColor, "\"><title>", EscapeXml(title), "</title>");
}

void AppendTitle(std::string& out, double x, absl::string_view title) {
  AppendText(out, x, 15, title, "start",
             absl::StrCat("font-size=\"", Px(kTitleFontPx), "\" font-weight=\"bold\""));
}

// The finite min and max of `values` into lo / hi (unchanged when none).
void Extend(absl::Span<const double> values, double& lo, double& hi) {
  for (double v : values) {
    if (!std::isfinite(v)) continue;
    lo = std::min(lo, v);
    hi = std::max(hi, v);
  }
}

// An axis: its range [lo, hi] and the ticks inside it. Given ends are kept
// exactly (ticks are only the nice values within them, so an odd end gets
// no label to collide with its neighbour's); the other ends are the data's,
// widened to whole tick steps.
struct AxisRange {
  double lo = 0, hi = 1;
  Ticks ticks;
};

AxisRange MakeAxis(const AxisSpec& axis, double lo, double hi, int target) {
  if (axis.min) lo = *axis.min;
  if (axis.max) hi = *axis.max;
  AxisRange out;
  out.ticks = NiceTicks(lo, hi, target);
  WidenRange(lo, hi);
  out.lo = axis.min ? lo : out.ticks.values.front();
  out.hi = axis.max ? hi : out.ticks.values.back();
  const double eps = out.ticks.step * 1e-9;
  std::vector<double> inside;
  for (double v : out.ticks.values) {
    if (v >= out.lo - eps && v <= out.hi + eps) inside.push_back(v);
  }
  out.ticks.values = std::move(inside);
  return out;
}

}  // namespace

AxisSpec Axis(std::string label, std::string unit, std::optional<double> min,
              std::optional<double> max) {
  AxisSpec axis;
  axis.label = std::move(label);
  axis.unit = std::move(unit);
  axis.min = min;
  axis.max = max;
  return axis;
}

Series Line(std::string label, std::vector<double> x, std::vector<double> y, std::string color,
            double width_px) {
  Series s;
  s.label = std::move(label);
  s.x = std::move(x);
  s.y = std::move(y);
  s.color = std::move(color);
  s.width_px = width_px;
  return s;
}

Series Dots(std::string label, std::vector<double> x, std::vector<double> y, std::string color,
            double diameter_px, double opacity) {
  Series s = Line(std::move(label), std::move(x), std::move(y), std::move(color), diameter_px);
  s.mark = Mark::kDots;
  s.opacity = opacity;
  return s;
}

std::string EscapeXml(absl::string_view text) {
  std::string out;
  out.reserve(text.size());
  for (char c : text) {
    if (c == '&') {
      out += "&amp;";
    } else if (c == '<') {
      out += "&lt;";
    } else if (c == '>') {
      out += "&gt;";
    } else if (c == '"') {
      out += "&quot;";
    } else if (c == '\'') {
      out += "&#39;";
    } else if (static_cast<unsigned char>(c) < 0x20 && c != '\t' && c != '\n' && c != '\r') {
      out += ' ';  // control characters are not allowed in XML
    } else {
      out += c;
    }
  }
  return out;
}

void WidenRange(double& lo, double& hi) {
  if (!std::isfinite(lo)) lo = std::isfinite(hi) ? hi - 1 : 0;
  if (!std::isfinite(hi)) hi = lo + 1;
  if (lo > hi) std::swap(lo, hi);
  if (lo == hi) {
    const double pad = std::max(1.0, std::abs(lo) / 10);
    lo -= pad;
    hi += pad;
  }
}

Ticks NiceTicks(double lo, double hi, int target_count) {
  WidenRange(lo, hi);
  target_count = std::max(target_count, 2);
  const double raw_step = (hi - lo) / target_count;
  const double power = std::pow(10.0, std::floor(std::log10(raw_step)));
  // The candidate closest to the raw step (in ratio), so the count stays
  // near the target whatever the range.
  double step = power;
  double best = std::numeric_limits<double>::infinity();
  for (double m : {1.0, 2.0, 2.5, 5.0, 10.0}) {
    const double ratio = std::abs(std::log(m * power / raw_step));
    if (ratio < best) {
      best = ratio;
      step = m * power;
    }
  }
  Ticks ticks;
  ticks.step = step;
  const double first = std::floor(lo / step + 1e-9);
  const double last = std::ceil(hi / step - 1e-9);
  for (double k = first; k <= last; ++k) {
    double v = k * step;
    if (std::abs(v) < step * 1e-9) v = 0;
    ticks.values.push_back(v);
  }
  return ticks;
}

std::string FormatTick(double value, double step) {
  int decimals = 0;
  if (step > 0 && std::isfinite(step)) {
    // Enough decimals that step's significant digits show (0.25 -> 2).
    while (decimals < 9 && std::abs(step * std::pow(10.0, decimals) -
                                    std::round(step * std::pow(10.0, decimals))) > 1e-6) {
      ++decimals;
    }
  }
  if (std::abs(value) < step * 1e-9) value = 0;
  std::string text = absl::StrFormat("%.*f", decimals, value);
  if (text.find_first_not_of("-0.") == std::string::npos && text[0] == '-') text.erase(0, 1);
  return text;
}

XySeries DownsampleMinMax(absl::Span<const double> x, absl::Span<const double> y, double x_min,
                          double x_max, int buckets) {
  CALIB_CHECK(x.size() == y.size()) << "x has " << x.size() << " values, y " << y.size();
  XySeries out;
  buckets = std::max(buckets, 1);
  if (x.size() <= static_cast<size_t>(2 * buckets)) {
    out.x.assign(x.begin(), x.end());
    out.y.assign(y.begin(), y.end());
    return out;
  }
  const double width = x_max > x_min ? (x_max - x_min) / buckets : 1;
  const size_t none = x.size();
  // The current bin's lowest and highest finite points.
  int bucket = -1;
  size_t lo = none, hi = none;
  auto flush = [&] {
    if (lo == none) return;
    for (size_t k : {std::min(lo, hi), std::max(lo, hi)}) {
      if (k == std::max(lo, hi) && lo == hi) break;
      out.x.push_back(x[k]);
      out.y.push_back(y[k]);
    }
    lo = hi = none;
    bucket = -1;
  };
  double last_x = kNaN;
  bool nan_seen = false;
  for (size_t i = 0; i < x.size(); ++i) {
    if (!std::isfinite(x[i]) || x[i] < x_min || x[i] > x_max) continue;
    if (!std::isfinite(y[i])) {
      nan_seen = true;
      continue;
    }
    // A NaN run between points farther apart than a bin is a visible gap.
    if (nan_seen && std::isfinite(last_x) && x[i] - last_x > width) {
      flush();
      out.x.push_back(last_x);
      out.y.push_back(kNaN);
    }
    nan_seen = false;
    const int b = std::min(buckets - 1, static_cast<int>((x[i] - x_min) / width));
    if (b != bucket) {
      flush();
      bucket = b;
      lo = hi = i;
    } else {
      if (y[i] < y[lo]) lo = i;
      if (y[i] > y[hi]) hi = i;
    }
    last_x = x[i];
  }
  flush();
  return out;
}

std::string RenderLineChart(const LineChart& chart) {
  double x_lo = std::numeric_limits<double>::infinity(), x_hi = -x_lo;
  double y_lo = x_lo, y_hi = -x_lo;
  bool any_point = false;
  for (const Series& s : chart.series) {
    CALIB_CHECK(s.x.size() == s.y.size())
        << "series '" << s.label << "': " << s.x.size() << " x, " << s.y.size() << " y";
    for (size_t i = 0; i < s.x.size(); ++i) {
      if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) continue;
      // With a given x range, the y range is that of the visible points.
      if ((chart.x.min && s.x[i] < *chart.x.min) || (chart.x.max && s.x[i] > *chart.x.max)) {
        continue;
      }
      any_point = true;
      x_lo = std::min(x_lo, s.x[i]);
      x_hi = std::max(x_hi, s.x[i]);
      y_lo = std::min(y_lo, s.y[i]);
      y_hi = std::max(y_hi, s.y[i]);
    }
  }
  for (const XBand& b : chart.bands) Extend({b.x_from, b.x_to}, x_lo, x_hi);
  for (const YBand& a : chart.areas) {
    CALIB_CHECK(a.x.size() == a.y_lo.size() && a.x.size() == a.y_hi.size())
        << "area '" << a.label << "': " << a.x.size() << " x, " << a.y_lo.size() << " y_lo, "
        << a.y_hi.size() << " y_hi";
    for (size_t i = 0; i < a.x.size(); ++i) {
      if (!std::isfinite(a.x[i]) || !std::isfinite(a.y_lo[i]) || !std::isfinite(a.y_hi[i])) {
        continue;
      }
      if ((chart.x.min && a.x[i] < *chart.x.min) || (chart.x.max && a.x[i] > *chart.x.max)) {
        continue;
      }
      any_point = true;
      Extend({a.x[i]}, x_lo, x_hi);
      Extend({a.y_lo[i], a.y_hi[i]}, y_lo, y_hi);
    }
  }
  if (chart.y_reference) Extend({*chart.y_reference}, y_lo, y_hi);

  std::vector<LegendItem> legend;
  for (const Series& s : chart.series) {
    if (s.label.empty()) continue;
    legend.push_back({s.label, s.color,
                      s.mark == Mark::kDots ? LegendItem::kDot
                      : s.dashed            ? LegendItem::kDashed
                                            : LegendItem::kLine});
  }
  for (const XBand& b : chart.bands) {
    if (!b.label.empty()) legend.push_back({b.label, b.color, LegendItem::kBox});
  }
  for (const YBand& a : chart.areas) {
    if (!a.label.empty()) legend.push_back({a.label, a.color, LegendItem::kBox, a.opacity});
  }

  const double width = chart.width_px, height = chart.height_px;
  const int y_target = std::max(2, static_cast<int>((height - 80) / 40));
  const AxisRange ya = MakeAxis(chart.y, y_lo, y_hi, y_target);
  const Ticks& yt = ya.ticks;
  double y_label_px = 0;
  for (double v : yt.values) y_label_px = std::max(y_label_px, TextWidthPx(FormatTick(v, yt.step)));
  const double left = 8 + 16 + y_label_px + 6;  // axis title, labels, tick gap
  const double right = 12;
  const int x_target = std::max(2, static_cast<int>((width - left - right) / 80));
  const AxisRange xa = MakeAxis(chart.x, x_lo, x_hi, x_target);
  const Ticks& xt = xa.ticks;
  const int rows = LegendRows(legend, width - left - right);
  const double top = 24 + rows * kLegendRowPx + 6;
  const double bottom = 40;
  const double plot_w = std::max(10.0, width - left - right);
  const double plot_h = std::max(10.0, height - top - bottom);
  const Scale sx{xa.lo, xa.hi, 0, plot_w};
  const Scale sy{ya.lo, ya.hi, plot_h, 0};

  std::string out;
  OpenSvg(out, chart.width_px, chart.height_px, chart.css_class, chart.title);
  AppendTitle(out, left, chart.title);
  AppendLegend(out, legend, left, 22, plot_w);

  // Grid and tick labels.
  absl::StrAppend(&out, "<g class=\"grid\" stroke=\"", kGridColor, "\" stroke-width=\"1\">");
  for (double v : xt.values) {
    absl::StrAppend(&out, "<path d=\"M", Px(left + sx(v)), " ", Px(top), "v", Px(plot_h), "\"/>");
  }
  for (double v : yt.values) {
    absl::StrAppend(&out, "<path d=\"M", Px(left), " ", Px(top + sy(v)), "h", Px(plot_w), "\"/>");
  }
  absl::StrAppend(&out, "</g><g class=\"ticks\">");
  for (double v : xt.values) {
    AppendText(out, left + sx(v), top + plot_h + 15, FormatTick(v, xt.step), "middle");
  }
  for (double v : yt.values) {
    AppendText(out, left - 6, top + sy(v) + 4, FormatTick(v, yt.step), "end");
  }
  absl::StrAppend(&out, "</g>");
  AppendText(out, left + plot_w / 2, height - 6, AxisTitle(chart.x), "middle",
             "class=\"axis-label\"");
  const double ylx = 14, yly = top + plot_h / 2;
  AppendText(
      out, ylx, yly, AxisTitle(chart.y), "middle",
      absl::StrCat("class=\"axis-label\" transform=\"rotate(-90 ", Px(ylx), " ", Px(yly), ")\""));

  // The plot area: a nested svg clips what lies outside it.
  absl::StrAppend(&out, "<svg class=\"plot\" x=\"", Px(left), "\" y=\"", Px(top), "\" width=\"",
                  Px(plot_w), "\" height=\"", Px(plot_h), "\" viewBox=\"0 0 ", Px(plot_w), " ",
                  Px(plot_h), "\">");
  for (const XBand& b : chart.bands) {
    const double x0 = sx(std::min(b.x_from, b.x_to)), x1 = sx(std::max(b.x_from, b.x_to));
    absl::StrAppend(&out, "<rect class=\"band\" x=\"", Px(x0), "\" y=\"0\" width=\"",
                    Px(std::max(0.0, x1 - x0)), "\" height=\"", Px(plot_h), "\" fill=\"", b.color,
                    "\"/>");
  }
  for (const YBand& a : chart.areas) AppendArea(out, a, sx, sy);
  if (chart.y_reference) {
    absl::StrAppend(&out, "<path d=\"M0 ", Px(sy(*chart.y_reference)), "h", Px(plot_w),
                    "\" stroke=\"#999\" stroke-width=\"1\"/>");
  }
  for (const Series& s : chart.series) {
    PathData path;
    bool in_run = false;
    for (size_t i = 0; i < s.x.size(); ++i) {
      if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) {
        in_run = false;
        continue;
      }
      const double px = sx(s.x[i]), py = sy(s.y[i]);
      if (s.mark == Mark::kDots) {
        path.Dot(px, py);
      } else if (in_run) {
        path.LineTo(px, py);
      } else {
        path.MoveTo(px, py);
      }
      in_run = true;
    }
    const std::string& d = path.str();
    if (d.empty()) continue;
    absl::StrAppend(&out, "<path class=\"series\" d=\"", d, "\" fill=\"none\" stroke=\"", s.color,
                    "\" stroke-width=\"", Px(s.width_px), "\"");
    if (s.mark == Mark::kDots) absl::StrAppend(&out, " stroke-linecap=\"round\"");
    if (s.mark == Mark::kLine) absl::StrAppend(&out, " stroke-linejoin=\"round\"");
    if (s.dashed) absl::StrAppend(&out, " stroke-dasharray=\"6 4\"");
    if (s.opacity < 1)
      absl::StrAppend(&out, " stroke-opacity=\"", absl::StrFormat("%.2f", s.opacity), "\"");
    absl::StrAppend(&out, "><title>", EscapeXml(s.label), "</title></path>");
  }
  if (!any_point) {
    AppendText(out, plot_w / 2, plot_h / 2, chart.empty_text, "middle", "fill=\"#888\"");
  }
  absl::StrAppend(&out, "</svg>");
  absl::StrAppend(&out, "<rect x=\"", Px(left), "\" y=\"", Px(top), "\" width=\"", Px(plot_w),
                  "\" height=\"", Px(plot_h), "\" fill=\"none\" stroke=\"", kAxisColor, "\"/>");
  absl::StrAppend(&out, "</svg>");
  return out;
}

std::string RenderBarChart(const BarChart& chart) {
  const size_t groups = chart.groups.size();
  for (const BarGroup& g : chart.groups) {
    CALIB_CHECK(g.values.size() == chart.categories.size())
        << "bar group '" << g.label << "': " << g.values.size() << " values for "
        << chart.categories.size() << " categories";
  }
  double lo = 0, hi = 0;
  for (const BarGroup& g : chart.groups) Extend(g.values, lo, hi);
  const int x_target = std::max(2, (chart.width_px - 200) / 80);
  const AxisRange xa = MakeAxis(chart.value_axis, lo, hi, x_target);
  const Ticks& xt = xa.ticks;

  std::vector<LegendItem> legend;
  for (const BarGroup& g : chart.groups) legend.push_back({g.label, g.color, LegendItem::kBox});
  double label_px = 0;
  for (const std::string& c : chart.categories) label_px = std::max(label_px, TextWidthPx(c));
  const double width = chart.width_px;
  const double left = std::min(label_px, width * 0.45) + 14;
  const double right = chart.value_decimals >= 0 ? 44 : 12;
  const double plot_w = std::max(10.0, width - left - right);
  const int rows = LegendRows(legend, width - 16);
  const double top = 24 + rows * kLegendRowPx + 8;
  const double group_gap = 7;
  const double category_px = std::max<size_t>(groups, 1) * chart.bar_height_px + group_gap;
  const double plot_h = std::max(category_px, category_px * chart.categories.size());
  const double bottom = 40;
  const int height = static_cast<int>(std::ceil(top + plot_h + bottom));
  const Scale sx{xa.lo, xa.hi, 0, plot_w};

  std::string out;
  OpenSvg(out, chart.width_px, height, chart.css_class, chart.title);
  AppendTitle(out, 8, chart.title);
  AppendLegend(out, legend, 8, 22, width - 16);
  absl::StrAppend(&out, "<g class=\"grid\" stroke=\"", kGridColor, "\">");
  for (double v : xt.values) {
    absl::StrAppend(&out, "<path d=\"M", Px(left + sx(v)), " ", Px(top), "v", Px(plot_h), "\"/>");
  }
  absl::StrAppend(&out, "</g><g class=\"ticks\">");
  for (double v : xt.values) {
    AppendText(out, left + sx(v), top + plot_h + 15, FormatTick(v, xt.step), "middle");
  }
  absl::StrAppend(&out, "</g>");
  AppendText(out, left + plot_w / 2, height - 6, AxisTitle(chart.value_axis), "middle",
             "class=\"axis-label\"");
  const double zero = left + sx(std::clamp(0.0, xa.lo, xa.hi));
  for (size_t c = 0; c < chart.categories.size(); ++c) {
    const double y0 = top + c * category_px + group_gap / 2;
    std::string label = chart.categories[c];
    // Labels wider than the reserved margin are cut (the full text is in
    // the bar's tooltip).
    const size_t max_chars = static_cast<size_t>((left - 14) / kCharPx + 1e-9);
    if (TextWidthPx(label, 1) > max_chars && max_chars > 1) {
      // Cut after max_chars - 1 characters (not bytes: UTF-8).
      size_t cut = 0;
      for (size_t chars = 0; cut < label.size(); ++cut) {
        if ((static_cast<unsigned char>(label[cut]) & 0xC0) != 0x80 && chars++ == max_chars - 1) {
          break;
        }
      }
      label = label.substr(0, cut) + "…";
    }
    AppendText(out, left - 6, y0 + groups * chart.bar_height_px / 2.0 + 4, label, "end",
               "class=\"category\"");
    for (size_t g = 0; g < groups; ++g) {
      const double v = chart.groups[g].values[c];
      const double y = y0 + g * chart.bar_height_px;
      const std::string tip =
          absl::StrCat(chart.categories[c], " ", chart.groups[g].label, ": ",
                       std::isfinite(v) ? FormatTick(v, 0.001) : "n/a", " ", chart.value_axis.unit);
      if (!std::isfinite(v)) {
        if (chart.value_decimals >= 0) {
          AppendText(out, zero + 3, y + chart.bar_height_px - 1, "n/a", "start",
                     "font-size=\"9\" fill=\"#888\"");
        }
        continue;
      }
      const double end = left + sx(std::clamp(v, xa.lo, xa.hi));
      absl::StrAppend(&out, "<rect class=\"bar\" x=\"", Px(std::min(zero, end)), "\" y=\"",
                      Px(y + 0.5), "\" width=\"", Px(std::max(0.5, std::abs(end - zero))),
                      "\" height=\"", Px(chart.bar_height_px - 1), "\" fill=\"",
                      chart.groups[g].color, "\"><title>", EscapeXml(tip), "</title></rect>");
      if (chart.value_decimals >= 0) {
        AppendText(out, std::max(zero, end) + 3, y + chart.bar_height_px - 1,
                   absl::StrFormat("%.*f", chart.value_decimals, v), "start", "font-size=\"9\"");
      }
    }
  }
  absl::StrAppend(&out, "<path d=\"M", Px(zero), " ", Px(top), "v", Px(plot_h), "\" stroke=\"",
                  kAxisColor, "\"/>");
  absl::StrAppend(&out, "</svg>");
  return out;
}

}  // namespace calib::report
