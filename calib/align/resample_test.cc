#include "calib/align/resample.h"

#include <cmath>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace calib::align {
namespace {

using ::testing::HasSubstr;

// Two channels, 1 kHz with uneven stamps: ch0 = 3 + 2t, ch1 = -5t.
struct Stream {
  std::vector<double> t_s;
  std::vector<double> values;
};
Stream LinearStream() {
  Stream s;
  for (int i = 0; i <= 1000; ++i) {
    const double t = 10.0 + i * 1e-3 + ((i % 3) - 1) * 2e-4;
    s.t_s.push_back(t);
    s.values.push_back(3 + 2 * t);
    s.values.push_back(-5 * t);
  }
  return s;
}

TEST(ResampleTest, ReproducesLinearSignalsExactlyWithOffset) {
  const Stream s = LinearStream();
  const double offset_s = 0.0083;  // sensor clock = mocap clock + offset
  std::vector<double> targets;
  for (int f = 0; f < 400; ++f) targets.push_back(10.0 + f / 480.0);
  absl::StatusOr<ResampledStream> r = ResampleStream(s.t_s, s.values, 2, targets, offset_s);
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->values.size(), targets.size() * 2);
  for (size_t f = 0; f < targets.size(); ++f) {
    const double t = targets[f] + offset_s;
    if (t < s.t_s.front()) {
      EXPECT_EQ(r->in_span[f], 0) << f;
      continue;
    }
    ASSERT_EQ(r->in_span[f], 1) << f;
    EXPECT_NEAR(r->Value(f, 0), 3 + 2 * t, 1e-9) << f;
    EXPECT_NEAR(r->Value(f, 1), -5 * t, 1e-9) << f;
  }
}

TEST(ResampleTest, FlagsTargetsOutsideTheSpanWithoutExtrapolating) {
  const std::vector<double> t_s = {1.0, 2.0, 3.0};
  const std::vector<double> v = {10, 20, 30};
  const std::vector<double> targets = {0.4, 0.5, 1.25, 2.5, 2.5, 2.6};
  absl::StatusOr<ResampledStream> r = ResampleStream(t_s, v, 1, targets, /*offset_s=*/0.5);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_THAT(r->in_span, ::testing::ElementsAre(0, 1, 1, 1, 1, 0));
  EXPECT_EQ(r->num_in_span, 4);
  EXPECT_TRUE(std::isnan(r->Value(0, 0)));
  EXPECT_DOUBLE_EQ(r->Value(1, 0), 10);  // exactly the first stamp
  EXPECT_DOUBLE_EQ(r->Value(2, 0), 17.5);
  EXPECT_DOUBLE_EQ(r->Value(3, 0), 30);  // exactly the last stamp
  EXPECT_TRUE(std::isnan(r->Value(5, 0)));
}

TEST(ResampleTest, MedianPrefilterRemovesASpike) {
  std::vector<double> t_s;
  std::vector<uint16_t> raw;
  for (int i = 0; i < 200; ++i) {
    t_s.push_back(i * 1e-3);
    raw.push_back(static_cast<uint16_t>(2000 + i));  // a ramp
  }
  raw[100] += 800;  // a single-sample ADC spike
  std::vector<double> targets = {0.0995, 0.1, 0.1004};
  absl::StatusOr<ResampledStream> filtered = ResampleStream(t_s, raw, 1, targets, 0);
  ASSERT_TRUE(filtered.ok()) << filtered.status();
  // The spike is replaced by a neighbour: within one sample step of the ramp.
  for (size_t k = 0; k < targets.size(); ++k) {
    EXPECT_NEAR(filtered->Value(k, 0), 2000 + 1000 * targets[k], 1.0 + 1e-9) << k;
  }
  // With the prefilter off, the spike goes through.
  absl::StatusOr<ResampledStream> unfiltered =
      ResampleStream(t_s, raw, 1, targets, 0, ResampleOptions{.median_window = 1});
  ASSERT_TRUE(unfiltered.ok());
  EXPECT_NEAR(unfiltered->Value(1, 0), 2900, 1e-9);
}

TEST(ResampleTest, MedianLeavesMonotonicStretchesUnchanged) {
  const std::vector<double> v = {1, 2, 4, 7, 7, 9, 8, 3};
  const std::vector<double> m = MedianPrefilter(v, 1, 3);
  EXPECT_THAT(m, ::testing::ElementsAre(1, 2, 4, 7, 7, 8, 8, 3));
}

TEST(ResampleTest, ValidationNamesFieldAndIndex) {
  const std::vector<double> t_s = {0, 1, 0.5, 2};
  const std::vector<double> v = {1, 2, 3, 4};
  EXPECT_THAT(ResampleStream(t_s, v, 1, {0.5}, 0).status().message(),
              HasSubstr("sensor_timestamps_s[2]"));
  const std::vector<double> ok_t = {0, 1, 2, 3};
  EXPECT_THAT(ResampleStream(ok_t, v, 2, {0.5}, 0).status().message(), HasSubstr("values.size()"));
  const std::vector<double> bad_v = {1, NAN, 3, 4};
  EXPECT_THAT(ResampleStream(ok_t, bad_v, 1, {0.5}, 0).status().message(),
              HasSubstr("values[1][0]"));
  EXPECT_THAT(ResampleStream(ok_t, v, 1, {0.5, 0.2}, 0).status().message(),
              HasSubstr("target_timestamps_s[1]"));
  EXPECT_THAT(ResampleStream(ok_t, v, 1, {0.5}, INFINITY).status().message(),
              HasSubstr("offset_s"));
  EXPECT_THAT(
      ResampleStream(ok_t, v, 1, {0.5}, 0, ResampleOptions{.median_window = 4}).status().message(),
      HasSubstr("ResampleOptions.median_window = 4"));
  EXPECT_EQ(ResampleStream(ok_t, v, 0, {0.5}, 0).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace calib::align
