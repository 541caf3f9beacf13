#include "client/report/svg_plot.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <tinyxml2.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <functional>
#include <limits>
#include <random>
#include <string>
#include <vector>

namespace calib::report {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::Not;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// Parses `svg` as XML; fails the test (and returns false) when it is not
// well-formed.
bool ParseXml(const std::string& svg, tinyxml2::XMLDocument& doc) {
  doc.Parse(svg.c_str(), svg.size());
  EXPECT_EQ(doc.ErrorID(), tinyxml2::XML_SUCCESS) << doc.ErrorStr() << "\n" << svg;
  return doc.ErrorID() == tinyxml2::XML_SUCCESS;
}

// Every element below `root` (depth first) for which `match` holds.
std::vector<const tinyxml2::XMLElement*> FindAll(
    const tinyxml2::XMLElement* root,
    const std::function<bool(const tinyxml2::XMLElement&)>& match) {
  std::vector<const tinyxml2::XMLElement*> out;
  for (const tinyxml2::XMLElement* e = root->FirstChildElement(); e != nullptr;
       e = e->NextSiblingElement()) {
    if (match(*e)) out.push_back(e);
    for (const tinyxml2::XMLElement* d : FindAll(e, match)) out.push_back(d);
  }
  return out;
}

auto HasClass(const std::string& name) {
  return [name](const tinyxml2::XMLElement& e) {
    const char* c = e.Attribute("class");
    return c != nullptr && std::string(c) == name;
  };
}

// The absolute (x, y) points of each sub-path of path data made of the
// commands RenderLineChart writes: M x y, l dx dy..., m dx dy, h dx.
std::vector<std::vector<std::pair<double, double>>> SubPaths(const std::string& d) {
  std::vector<std::vector<std::pair<double, double>>> out;
  double cx = 0, cy = 0;
  char command = 0;
  const char* p = d.c_str();
  auto number = [&p] {
    while (*p == ' ') ++p;
    char* end = nullptr;
    const double v = std::strtod(p, &end);
    EXPECT_NE(end, p) << "not a number at '" << p << "'";
    p = end;
    return v;
  };
  while (*p != '\0') {
    if (*p == ' ') {
      ++p;
    } else if (std::isalpha(static_cast<unsigned char>(*p))) {
      command = *p++;
    } else if (command == 'h') {
      cx += number();
    } else {
      const double a = number(), b = number();
      if (command == 'M' || command == 'm') {
        cx = command == 'M' ? a : cx + a;
        cy = command == 'M' ? b : cy + b;
        out.push_back({{cx, cy}});
      } else {
        EXPECT_EQ(command, 'l') << d;
        cx += a;
        cy += b;
        out.back().emplace_back(cx, cy);
      }
    }
  }
  return out;
}

TEST(EscapeXmlTest, EscapesMarkupAndQuotesAndDropsControlCharacters) {
  EXPECT_EQ(EscapeXml(R"(<a href="x">&'</a>)"), "&lt;a href=&quot;x&quot;&gt;&amp;&#39;&lt;/a&gt;");
  EXPECT_EQ(EscapeXml("ok\x01text\ttab"), "ok text\ttab");
  EXPECT_EQ(EscapeXml("µm → °"), "µm → °");  // UTF-8 passes through
}

TEST(NiceTicksTest, PicksOneTwoTwoAndAHalfOrFiveTimesAPowerOfTen) {
  Ticks t = NiceTicks(0, 10, 5);
  EXPECT_DOUBLE_EQ(t.step, 2);
  EXPECT_THAT(t.values, ElementsAre(0, 2, 4, 6, 8, 10));
  t = NiceTicks(-3.7, 96.2, 5);
  EXPECT_DOUBLE_EQ(t.step, 20);
  EXPECT_THAT(t.values, ElementsAre(-20, 0, 20, 40, 60, 80, 100));
  t = NiceTicks(0, 1, 4);
  EXPECT_DOUBLE_EQ(t.step, 0.25);
  EXPECT_EQ(t.values.size(), 5u);
  t = NiceTicks(1200, 3100, 4);
  EXPECT_DOUBLE_EQ(t.step, 500);
  EXPECT_THAT(t.values, ElementsAre(1000, 1500, 2000, 2500, 3000, 3500));
}

TEST(NiceTicksTest, CoversAnyRangeWithAboutTheTargetCount) {
  std::mt19937 rng(1234);
  std::uniform_real_distribution<double> exponent(-6, 6), unit(-1, 1);
  for (int trial = 0; trial < 2000; ++trial) {
    const double scale = std::pow(10.0, exponent(rng));
    double lo = unit(rng) * scale, hi = unit(rng) * scale;
    if (lo > hi) std::swap(lo, hi);
    if (lo == hi) continue;
    const Ticks t = NiceTicks(lo, hi, 5);
    ASSERT_GE(t.values.size(), 3u) << lo << " " << hi;
    EXPECT_LE(t.values.size(), 12u) << lo << " " << hi;
    EXPECT_LE(t.values.front(), lo + t.step * 1e-9) << lo << " " << hi;
    EXPECT_GE(t.values.back(), hi - t.step * 1e-9) << lo << " " << hi;
    // The step is m * 10^k with m in {1, 2, 2.5, 5}.
    const double m = t.step / std::pow(10.0, std::floor(std::log10(t.step) + 1e-12));
    EXPECT_TRUE(std::abs(m - 1) < 1e-9 || std::abs(m - 2) < 1e-9 || std::abs(m - 2.5) < 1e-9 ||
                std::abs(m - 5) < 1e-9)
        << t.step;
  }
}

TEST(NiceTicksTest, DegenerateRangesAreWidened) {
  Ticks t = NiceTicks(5, 5, 4);
  EXPECT_LE(t.values.front(), 4);
  EXPECT_GE(t.values.back(), 6);
  t = NiceTicks(kNaN, kNaN, 4);
  EXPECT_LE(t.values.front(), 0);
  EXPECT_GE(t.values.back(), 1);
  double lo = 3, hi = 1;
  WidenRange(lo, hi);
  EXPECT_EQ(lo, 1);
  EXPECT_EQ(hi, 3);
}

TEST(FormatTickTest, UsesTheStepsDecimalsAndNeverMinusZero) {
  EXPECT_EQ(FormatTick(0.25, 0.25), "0.25");
  EXPECT_EQ(FormatTick(1500, 500), "1500");
  EXPECT_EQ(FormatTick(2.5, 2.5), "2.5");
  EXPECT_EQ(FormatTick(-1e-17, 0.1), "0.0");
  EXPECT_EQ(FormatTick(-0.0, 1), "0");
  EXPECT_EQ(FormatTick(-40, 20), "-40");
  EXPECT_EQ(FormatTick(0.0002, 0.0001), "0.0002");
}

TEST(DownsampleMinMaxTest, KeepsExtremesWithinTwoPointsPerBucket) {
  std::vector<double> x, y;
  for (int i = 0; i < 100000; ++i) {
    x.push_back(i * 1e-3);
    y.push_back(std::sin(i * 1e-3) + (i == 51234 ? 5 : 0));  // one spike
  }
  const XySeries s = DownsampleMinMax(x, y, 0, 100, 200);
  EXPECT_LE(s.x.size(), 400u);
  EXPECT_GE(s.x.size(), 390u);
  EXPECT_DOUBLE_EQ(*std::max_element(s.y.begin(), s.y.end()), y[51234]);
  EXPECT_DOUBLE_EQ(*std::min_element(s.y.begin(), s.y.end()),
                   *std::min_element(y.begin(), y.end()));
  EXPECT_TRUE(std::is_sorted(s.x.begin(), s.x.end()));
}

TEST(DownsampleMinMaxTest, WideNanRunsBecomeGapsNarrowOnesAreDropped) {
  std::vector<double> x, y;
  for (int i = 0; i < 10000; ++i) {
    x.push_back(i);
    // A 2000-sample hole, and a sporadic NaN every 10th sample elsewhere.
    y.push_back((i >= 4000 && i < 6000) || i % 10 == 5 ? kNaN : std::sin(i * 0.01));
  }
  const XySeries s = DownsampleMinMax(x, y, 0, 10000, 100);
  EXPECT_LE(s.x.size(), 201u);
  std::vector<double> gaps_at;
  for (size_t i = 0; i < s.y.size(); ++i) {
    if (std::isnan(s.y[i])) gaps_at.push_back(s.x[i]);
  }
  EXPECT_THAT(gaps_at, ElementsAre(3999));
  const XySeries same = DownsampleMinMax({0, 1, 2}, {3, kNaN, 5}, 0, 2, 100);
  EXPECT_EQ(same.x.size(), 3u);
  EXPECT_TRUE(std::isnan(same.y[1]));
}

LineChart TwoPointChart() {
  LineChart chart;
  chart.title = "angle <FFJ3> & more";
  chart.height_px = 280;  // five y steps: ticks every 2
  chart.x = Axis("time", "s", 0.0, 10.0);
  chart.y = Axis("angle", "deg", 0.0, 10.0);
  chart.series.push_back(Line("new", {0, 10}, {0, 10}, "#1565c0"));
  return chart;
}

TEST(RenderLineChartTest, IsWellFormedXmlWithEscapedTitleAndUnitLabels) {
  const std::string svg = RenderLineChart(TwoPointChart());
  tinyxml2::XMLDocument doc;
  ASSERT_TRUE(ParseXml(svg, doc));
  EXPECT_STREQ(doc.RootElement()->Name(), "svg");
  EXPECT_STREQ(doc.RootElement()->FirstChildElement("title")->GetText(), "angle <FFJ3> & more");
  EXPECT_THAT(svg, HasSubstr(">time (s)</text>"));
  EXPECT_THAT(svg, HasSubstr(">angle (deg)</text>"));
  EXPECT_THAT(svg, HasSubstr(">new</text>"));  // the legend
  EXPECT_THAT(svg, Not(HasSubstr("http")));
  EXPECT_THAT(svg, Not(HasSubstr("<script")));
}

TEST(RenderLineChartTest, MapsTheAxisRangeOntoThePlotArea) {
  tinyxml2::XMLDocument doc;
  ASSERT_TRUE(ParseXml(RenderLineChart(TwoPointChart()), doc));
  const auto plots = FindAll(doc.RootElement(), HasClass("plot"));
  ASSERT_EQ(plots.size(), 1u);
  const double w = plots[0]->DoubleAttribute("width"), h = plots[0]->DoubleAttribute("height");
  EXPECT_GT(w, 300);
  EXPECT_GT(h, 150);
  const auto series = FindAll(doc.RootElement(), HasClass("series"));
  ASSERT_EQ(series.size(), 1u);
  const auto paths = SubPaths(series[0]->Attribute("d"));
  ASSERT_EQ(paths.size(), 1u);
  ASSERT_EQ(paths[0].size(), 2u);
  // (0, 0) is the bottom-left corner, (10, 10) the top-right one.
  EXPECT_NEAR(paths[0][0].first, 0, 0.05);
  EXPECT_NEAR(paths[0][0].second, h, 0.05);
  EXPECT_NEAR(paths[0][1].first, w, 0.05);
  EXPECT_NEAR(paths[0][1].second, 0, 0.05);
  // Tick labels 0, 2, ..., 10 on both axes.
  const auto ticks = FindAll(doc.RootElement(), [](const tinyxml2::XMLElement& e) {
    return std::string(e.Name()) == "text" && e.Parent()->ToElement()->Attribute("class") &&
           std::string(e.Parent()->ToElement()->Attribute("class")) == "ticks";
  });
  std::vector<std::string> labels;
  for (const auto* t : ticks) labels.push_back(t->GetText());
  EXPECT_THAT(labels, ElementsAre("0", "2", "4", "6", "8", "10", "0", "2", "4", "6", "8", "10"));
}

TEST(RenderLineChartTest, NanBreaksTheLineAndDotsSkipIt) {
  LineChart chart = TwoPointChart();
  chart.series[0] = Line("gappy", {0, 1, 2, 3, 4, 5}, {1, 2, kNaN, 4, 5, 6}, "#000");
  chart.series.push_back(Dots("dots", {1, 2, 3}, {1, kNaN, 3}, "#000"));
  tinyxml2::XMLDocument doc;
  ASSERT_TRUE(ParseXml(RenderLineChart(chart), doc));
  const auto series = FindAll(doc.RootElement(), HasClass("series"));
  ASSERT_EQ(series.size(), 2u);
  const auto runs = SubPaths(series[0]->Attribute("d"));
  ASSERT_EQ(runs.size(), 2u);
  EXPECT_EQ(runs[0].size(), 2u);
  EXPECT_EQ(runs[1].size(), 3u);
  const std::string dots = series[1]->Attribute("d");
  EXPECT_EQ(std::count(dots.begin(), dots.end(), 'h'), 2);
  const auto dot_points = SubPaths(dots);
  ASSERT_EQ(dot_points.size(), 2u);
  // y = 1 and 3 on a 0..10 axis: 90% and 70% of the plot height down.
  const double h = FindAll(doc.RootElement(), HasClass("plot"))[0]->DoubleAttribute("height");
  EXPECT_NEAR(dot_points[0][0].second, 0.9 * h, 0.1);
  EXPECT_NEAR(dot_points[1][0].second, 0.7 * h, 0.1);
  EXPECT_STREQ(series[1]->Attribute("stroke-linecap"), "round");
}

TEST(RenderLineChartTest, BandsAndEmptyCharts) {
  LineChart chart = TwoPointChart();
  chart.bands.push_back({2, 4, "covered", "#eee"});
  tinyxml2::XMLDocument doc;
  ASSERT_TRUE(ParseXml(RenderLineChart(chart), doc));
  const auto plots = FindAll(doc.RootElement(), HasClass("plot"));
  const auto bands = FindAll(doc.RootElement(), HasClass("band"));
  ASSERT_EQ(bands.size(), 1u);
  const double w = plots[0]->DoubleAttribute("width");
  EXPECT_NEAR(bands[0]->DoubleAttribute("x"), 0.2 * w, 0.1);
  EXPECT_NEAR(bands[0]->DoubleAttribute("width"), 0.2 * w, 0.1);

  LineChart empty;
  empty.title = "nothing";
  empty.empty_text = "no angles here";
  empty.series.push_back(Line("all nan", {1, 2}, {kNaN, kNaN}, "#000"));
  const std::string svg = RenderLineChart(empty);
  tinyxml2::XMLDocument empty_doc;
  ASSERT_TRUE(ParseXml(svg, empty_doc));
  EXPECT_THAT(svg, HasSubstr(">no angles here</text>"));
}

TEST(RenderLineChartTest, AreasAreFilledBetweenTheirLinesAndNanBreaksThem) {
  LineChart chart = TwoPointChart();
  chart.areas.push_back({"new ± 1σ", {1, 2, 3, 4, 5}, {1, 2, kNaN, 4, 5}, {3, 4, 5, 6, 7}});
  const std::string svg = RenderLineChart(chart);
  tinyxml2::XMLDocument doc;
  ASSERT_TRUE(ParseXml(svg, doc));
  const auto areas = FindAll(doc.RootElement(), HasClass("area"));
  ASSERT_EQ(areas.size(), 1u);
  const std::string d = areas[0]->Attribute("d");
  EXPECT_EQ(std::count(d.begin(), d.end(), 'z'), 2) << d;
  const auto runs = SubPaths(d);
  ASSERT_EQ(runs.size(), 2u);
  // Out along y_hi, back along y_lo: (1, 3), (2, 4), (2, 2), (1, 1).
  ASSERT_EQ(runs[0].size(), 4u);
  const auto plot = FindAll(doc.RootElement(), HasClass("plot"))[0];
  const double w = plot->DoubleAttribute("width"), h = plot->DoubleAttribute("height");
  EXPECT_NEAR(runs[0][0].first, 0.1 * w, 0.1);
  EXPECT_NEAR(runs[0][0].second, 0.7 * h, 0.1);
  EXPECT_NEAR(runs[0][2].first, 0.2 * w, 0.1);
  EXPECT_NEAR(runs[0][2].second, 0.8 * h, 0.1);
  EXPECT_NEAR(runs[0][3].second, 0.9 * h, 0.1);
  EXPECT_EQ(runs[1].size(), 4u);
  EXPECT_THAT(svg, HasSubstr(">new ± 1σ</text>"));  // the legend
  EXPECT_THAT(svg, HasSubstr("fill-opacity=\"0.20\""));

  // Without a given y range the area widens it: y_hi = 20 reaches the top.
  LineChart open = chart;
  open.y = Axis("angle", "deg");
  open.areas[0].y_hi = {3, 4, 5, 6, 20};
  tinyxml2::XMLDocument open_doc;
  ASSERT_TRUE(ParseXml(RenderLineChart(open), open_doc));
  const auto open_runs =
      SubPaths(FindAll(open_doc.RootElement(), HasClass("area"))[0]->Attribute("d"));
  ASSERT_EQ(open_runs.size(), 2u);
  EXPECT_NEAR(open_runs[1][1].second, 0, 0.1);  // (5, 20)
}

TEST(RenderBarChartTest, BarsAreProportionalAndNanIsMarked) {
  BarChart chart;
  chart.title = "loop test";
  chart.value_axis = Axis("error", "mm");
  chart.categories = {"th-ff", "th-<mf>"};
  chart.groups = {{"manual", "#e07b00", {1.0, 2.0}}, {"new", "#1565c0", {0.5, kNaN}}};
  const std::string svg = RenderBarChart(chart);
  tinyxml2::XMLDocument doc;
  ASSERT_TRUE(ParseXml(svg, doc));
  const auto bars = FindAll(doc.RootElement(), HasClass("bar"));
  ASSERT_EQ(bars.size(), 3u);
  const double w1 = bars[0]->DoubleAttribute("width");   // manual th-ff = 1
  const double w05 = bars[1]->DoubleAttribute("width");  // new th-ff = 0.5
  const double w2 = bars[2]->DoubleAttribute("width");   // manual th-mf = 2
  EXPECT_NEAR(w2, 2 * w1, 0.2);
  EXPECT_NEAR(w05, 0.5 * w1, 0.2);
  EXPECT_THAT(svg, HasSubstr(">n/a</text>"));
  EXPECT_THAT(svg, HasSubstr("th-&lt;mf&gt;"));
  EXPECT_THAT(svg, HasSubstr(">error (mm)</text>"));
  EXPECT_THAT(svg, HasSubstr(">2.00</text>"));
}

}  // namespace
}  // namespace calib::report
