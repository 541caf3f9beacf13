#include "calib/pipeline/session_data.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>

namespace calib::pipeline {
namespace {

using ::testing::HasSubstr;

TEST(SessionWindowOptionsTest, ValidateNamesTheField) {
  EXPECT_TRUE(SessionWindowOptions{}.Validate().ok());
  SessionWindowOptions o;
  o.chunk_s = 0;
  EXPECT_THAT(o.Validate().message(), HasSubstr("SessionWindowOptions.chunk_s = 0"));
  o = {};
  o.max_offset_s = o.min_offset_s - 1;
  EXPECT_THAT(o.Validate().message(), HasSubstr("max_offset_s"));
  o = {};
  o.max_kept_s = -1;
  EXPECT_THAT(o.Validate().message(), HasSubstr("max_kept_s = -1"));
  o = {};
  o.max_frames = -1;
  EXPECT_THAT(o.Validate().message(), HasSubstr("max_frames = -1"));
}

// The stride the engine's final pass would take of the whole session
// (TrackingOptions::max_fit_frames_per_session of 15000): a 10-minute 480 Hz
// session's 288000 frames give every 20th, which the final pass then takes
// one by one.
TEST(SessionWindowsTest, FrameStrideIsTheFinalPassStride) {
  SessionWindows w = SessionWindows::Plan(0, 600, {.max_kept_s = 600, .max_frames = 15000}, 288000);
  EXPECT_FALSE(w.whole());
  EXPECT_TRUE(w.chunks().empty());
  EXPECT_EQ(w.frame_step(), 20);
  for (int64_t f = 0; f < 200; ++f) EXPECT_EQ(w.KeepNextFrame(f / 480.0), f % 20 == 0) << f;
  EXPECT_TRUE(w.KeepSample(0.001));  // every sensor sample
  // At most max_frames: no stride; unknown frame count: none either.
  EXPECT_TRUE(SessionWindows::Plan(0, 600, {.max_frames = 15000}, 15000).whole());
  EXPECT_TRUE(SessionWindows::Plan(0, 600, {.max_frames = 15000}).whole());
  // In chunks: the stride over the frames the chunks keep (a third of
  // 864000, with one spare per chunk), so at most max_frames are left.
  const SessionWindows c =
      SessionWindows::Plan(0, 1800, {.max_kept_s = 600, .max_frames = 15000}, 864000);
  ASSERT_EQ(c.chunks().size(), 30u);
  EXPECT_EQ(c.frame_step(), 20);  // ceil((288000 + 30) / 15000)
}

TEST(SessionWindowsTest, ShortSessionIsKeptWhole) {
  const SessionWindows w = SessionWindows::Plan(0, 240, {.max_kept_s = 240});
  EXPECT_TRUE(w.whole());
  EXPECT_TRUE(w.KeepFrame(-5));
  EXPECT_TRUE(w.KeepSample(1e6));
  EXPECT_TRUE(SessionWindows::Plan(0, 3600, {.max_kept_s = 0}).whole());
}

TEST(SessionWindowsTest, LongSessionKeepsEvenChunksOfTheBudget) {
  // 1800 s, 240 s kept in 12 chunks of 20 s, one centred in each 150 s slot.
  const SessionWindows w = SessionWindows::Plan(100, 1900, {.max_kept_s = 240, .chunk_s = 20});
  ASSERT_EQ(w.chunks().size(), 12u);
  double kept_s = 0;
  for (size_t i = 0; i < w.chunks().size(); ++i) {
    const auto [begin, end] = w.chunks()[i];
    kept_s += end - begin;
    EXPECT_NEAR(0.5 * (begin + end), 100 + 150 * (i + 0.5), 1e-9) << i;
  }
  EXPECT_NEAR(kept_s, 240, 1e-9);
  const double b = w.chunks()[3].first, e = w.chunks()[3].second;
  EXPECT_TRUE(w.KeepFrame(b));
  EXPECT_TRUE(w.KeepFrame(e));
  EXPECT_TRUE(w.KeepFrame(0.5 * (b + e)));
  EXPECT_FALSE(w.KeepFrame(b - 1e-6));
  EXPECT_FALSE(w.KeepFrame(e + 1e-6));
  EXPECT_FALSE(w.KeepFrame(100));  // before the first chunk
  // Sensor samples: the chunk widened by the offsets (+-100 ms) and 10 ms.
  EXPECT_TRUE(w.KeepSample(b - 0.109));
  EXPECT_FALSE(w.KeepSample(b - 0.111));
  EXPECT_TRUE(w.KeepSample(e + 0.109));
  EXPECT_FALSE(w.KeepSample(e + 0.111));
}

TEST(SessionWindowsTest, SensorWindowFollowsAGivenOffset) {
  const SessionWindows w = SessionWindows::Plan(
      0, 1000, {.max_kept_s = 100, .chunk_s = 100, .min_offset_s = 0.5, .max_offset_s = 0.5});
  ASSERT_EQ(w.chunks().size(), 1u);
  const double b = w.chunks()[0].first, e = w.chunks()[0].second;
  EXPECT_FALSE(w.KeepSample(b));  // the sensor clock is 0.5 s ahead
  EXPECT_TRUE(w.KeepSample(b + 0.495));
  EXPECT_TRUE(w.KeepSample(e + 0.505));
  EXPECT_FALSE(w.KeepSample(e + 0.52));
}

TEST(KeepWindowsTest, CopiesTheKeptFramesAndSamples) {
  SessionData s;
  s.id = "s";
  s.marker_ids = {"a", "b"};
  s.joints = {"J1"};
  for (int f = 0; f < 1000; ++f) {  // 10 Hz mocap over 100 s, 100 Hz sensors
    s.mocap_timestamps_s.push_back(0.1 * f);
    for (int m = 0; m < 2; ++m) {
      for (int a = 0; a < 3; ++a) s.positions_m.push_back(static_cast<float>(f + 0.1 * m));
      s.visible.push_back(static_cast<uint8_t>((f + m) % 2));
    }
  }
  for (int i = 0; i < 10000; ++i) {
    s.sensor_timestamps_s.push_back(0.01 * i);
    s.raw.push_back(i);
  }
  ASSERT_TRUE(s.Validate().ok());
  const SessionWindows w = SessionWindows::Plan(0, 99.9, {.max_kept_s = 20, .chunk_s = 10});
  ASSERT_EQ(w.chunks().size(), 2u);
  const SessionData k = KeepWindows(s, w);
  ASSERT_TRUE(k.Validate().ok()) << k.Validate();
  // ~100 frames per 10 s chunk; ~1022 samples per chunk (10.22 s).
  EXPECT_NEAR(static_cast<double>(k.num_frames()), 200, 2);
  EXPECT_NEAR(static_cast<double>(k.num_samples()), 2 * 1022, 4);
  for (int64_t f = 0; f < k.num_frames(); ++f) {
    const double t = k.mocap_timestamps_s[f];
    ASSERT_TRUE(w.KeepFrame(t));
    const int original = static_cast<int>(std::lround(t / 0.1));
    EXPECT_EQ(k.positions_m[6 * f + 3], static_cast<float>(original + 0.1)) << f;
    EXPECT_EQ(k.visible[2 * f], original % 2) << f;
  }
  for (int64_t i = 0; i < k.num_samples(); ++i) {
    EXPECT_EQ(k.raw[i], std::lround(k.sensor_timestamps_s[i] / 0.01)) << i;
  }
  // Whole: an identical copy.
  const SessionData all = KeepWindows(s, SessionWindows());
  EXPECT_EQ(all.raw, s.raw);
  EXPECT_EQ(all.positions_m, s.positions_m);
  // A frame stride: every 4th frame (1000 -> 250), each with its own
  // values, and every sensor sample.
  const SessionData strided =
      KeepWindows(s, SessionWindows::Plan(0, 99.9, {.max_frames = 250}, 1000));
  ASSERT_TRUE(strided.Validate().ok()) << strided.Validate();
  ASSERT_EQ(strided.num_frames(), 250);
  EXPECT_EQ(strided.num_samples(), s.num_samples());
  for (int64_t f = 0; f < strided.num_frames(); ++f) {
    EXPECT_EQ(strided.mocap_timestamps_s[f], s.mocap_timestamps_s[4 * f]);
    EXPECT_EQ(strided.positions_m[6 * f + 3], s.positions_m[6 * 4 * f + 3]);
    EXPECT_EQ(strided.visible[2 * f + 1], s.visible[2 * 4 * f + 1]);
  }
}

}  // namespace
}  // namespace calib::pipeline
