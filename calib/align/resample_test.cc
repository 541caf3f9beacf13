#include "calib/align/resample.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <random>
#include <vector>

#include "calib/align/interpolate_internal.h"
#include "calib/thread_budget.h"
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

// Bitwise equality (NaN where out of span compares equal to NaN).
bool SameBits(const std::vector<double>& a, const std::vector<double>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0;
}

// A minute of a 4-channel 1 kHz stream with jittered and repeated stamps and
// ADC spikes: several prefilter and interpolation blocks, seams included.
TEST(ResampleTest, ThreadBudgetGivesBitIdenticalResults) {
  constexpr int kChannels = 4;
  std::mt19937 rng(12);  // raw engine output: the same stream on every platform
  std::vector<double> t_s;
  std::vector<double> values;
  double t = 5.0;
  for (int i = 0; i < 60000; ++i) {
    if (i % 997 != 0) t += 1e-3 + (static_cast<double>(rng() % 201) - 100) * 1e-6;  // repeats
    t_s.push_back(t);
    for (int c = 0; c < kChannels; ++c) {
      double v = 2000 + 900 * std::sin(0.7 * t * (c + 1)) + static_cast<double>(rng() % 7);
      if (rng() % 5000 == 0) v += 700;  // a spike
      values.push_back(v);
    }
  }
  std::vector<double> targets;  // from before the stream's start to after its end
  for (int f = 0; f < 30000; ++f) targets.push_back(4.0 + f / 480.0);
  const double offset_s = 0.0077;

  // The reference: the per-channel median pass and one interpolation sweep
  // over all targets, as before the split into blocks.
  std::vector<double> want_filtered = values;
  const int64_t n = static_cast<int64_t>(t_s.size());
  for (int c = 0; c < kChannels; ++c) {
    for (int64_t i = 0; i < n; ++i) {
      double w[3];
      for (int k = -1; k <= 1; ++k)
        w[k + 1] = values[std::clamp<int64_t>(i + k, 0, n - 1) * kChannels + c];
      std::nth_element(w, w + 1, w + 3);
      want_filtered[i * kChannels + c] = w[1];
    }
  }
  std::vector<double> q;
  for (double target : targets) q.push_back(target + offset_s);
  std::vector<double> want_values(q.size() * kChannels);
  std::vector<uint8_t> want_in_span(q.size());
  internal::InterpolateSorted(t_s, want_filtered.data(), kChannels, q.data(), q.size(),
                              want_values.data(), want_in_span.data());
  ASSERT_GT(std::count(want_in_span.begin(), want_in_span.end(), 0), 0);  // both ends covered
  ASSERT_GT(std::count(want_in_span.begin(), want_in_span.end(), 1), 20000);

  for (int slots : {1, 2}) {
    SCOPED_TRACE(slots);
    ThreadBudget budget(slots);
    ThreadBudget::Lease base = budget.Acquire();  // the caller's own slot
    EXPECT_TRUE(SameBits(MedianPrefilter(values, kChannels, 3, &budget), want_filtered));
    absl::StatusOr<ResampledStream> r =
        ResampleStream(t_s, values, kChannels, targets, offset_s, {}, &budget);
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_TRUE(SameBits(r->values, want_values));
    EXPECT_EQ(r->in_span, want_in_span);
    EXPECT_EQ(budget.in_use(), 1);  // the extra slot went back
  }
}

// Checked in blocks on the budget: still the first bad value of the stream.
TEST(ResampleTest, ValidationNamesTheFirstBadValueWithThreads) {
  std::vector<double> t_s;
  std::vector<double> v;
  for (int i = 0; i < 40000; ++i) {
    t_s.push_back(i * 1e-3);
    v.push_back(i);
    v.push_back(-i);
  }
  v[2 * 35000] = NAN;      // a later block
  v[2 * 20000 + 1] = NAN;  // the first one, in an earlier block
  ThreadBudget budget(2);
  ThreadBudget::Lease base = budget.Acquire();
  EXPECT_THAT(ResampleStream(t_s, v, 2, {0.5}, 0, {}, &budget).status().message(),
              HasSubstr("values[20000][1]"));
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
