#include "calib/sim/jig.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <string>
#include <vector>

#include "calib/model.h"
#include "calib/robot_spec_proto.h"
#include "calib/sim/simulator.h"
#include "calib/testing/builtin_hand.h"

namespace calib::sim {
namespace {

constexpr double kDeg = M_PI / 180.0;

// The built-in hand's config and its sensors' joint ranges from the MJCF.
struct Hand {
  RobotSpec spec;
  std::vector<JointInterval> ranges;
};

const Hand& BuiltinHand() {
  static const Hand* hand = new Hand{::calib::testing::BuiltinHand().spec,
                                     SensorJointRanges(::calib::testing::BuiltinHand())};
  return *hand;
}

std::vector<TrueSensor> Sensors(uint64_t seed) {
  auto s = MakeTrueSensors(BuiltinHand().spec, BuiltinHand().ranges, {}, seed);
  EXPECT_TRUE(s.ok()) << s.status();
  return *s;
}

std::vector<JigCalibration> Jig(uint64_t seed, const JigOptions& o = {}) {
  auto j = SimulateJigCalibration(Sensors(seed), o, seed);
  EXPECT_TRUE(j.ok()) << j.status();
  return *j;
}

std::vector<double> Angles(double lo_deg, double hi_deg) {
  return JigAnglesDeg({lo_deg * kDeg, hi_deg * kDeg}, JigOptions{});
}

TEST(JigAngles, ShadowStyleGrids) {
  using V = std::vector<double>;
  EXPECT_EQ(Angles(0, 90), (V{0, 22.5, 45, 67.5, 90}));
  EXPECT_EQ(Angles(-15, 90), (V{0, 22.5, 45, 67.5, 90}));
  EXPECT_EQ(Angles(-20, 20), (V{-20, -10, 0, 10, 20}));
  EXPECT_EQ(Angles(-28, 10), (V{-20, -10, 0, 10}));
  EXPECT_EQ(Angles(-60, 60), (V{-45, -22.5, 0, 22.5, 45}));
  EXPECT_EQ(Angles(0, 70), (V{0, 22.5, 45, 67.5}));
  EXPECT_EQ(Angles(-40, 40), (V{-30, -15, 0, 15, 30}));
  EXPECT_EQ(Angles(-12, 12), (V{-10, -5, 0, 5, 10}));
  EXPECT_EQ(Angles(0, 3).size(), 3u);  // tiny range: ends and middle
}

TEST(JigOptions, ValidateNamesFieldValueAndRule) {
  EXPECT_TRUE(JigOptions{}.Validate().ok());
  JigOptions o;
  o.thumb_placement_sigma_deg = -2;
  EXPECT_NE(o.Validate().message().find("thumb_placement_sigma_deg = -2"), std::string::npos);
  o = {};
  o.max_points = 2;
  EXPECT_NE(o.Validate().message().find("max_points"), std::string::npos);
  EXPECT_FALSE(SimulateJigCalibration(Sensors(1), o, 1).ok());
}

// The table's error against the true curve has the configured size: RMS over
// points far from a hard stop (where clamping folds the error) is the
// placement sigma; the thumb's is the thumb sigma.
TEST(SimulateJigCalibration, ErrorsHaveTheConfiguredSize) {
  const JigOptions o;
  double finger2 = 0, thumb2 = 0, all_finger2 = 0, all_thumb2 = 0;
  int nf = 0, nt = 0, anf = 0, ant = 0;
  for (uint64_t seed = 1; seed <= 300; ++seed) {
    const std::vector<TrueSensor> sensors = Sensors(seed);
    auto jig = SimulateJigCalibration(sensors, o, seed);
    ASSERT_TRUE(jig.ok());
    for (size_t k = 0; k < sensors.size(); ++k) {
      const bool thumb = sensors[k].joint().rfind("TH", 0) == 0;
      const double sigma = thumb ? o.thumb_placement_sigma_deg : o.finger_placement_sigma_deg;
      const double lo = sensors[k].range().lower_rad / kDeg;
      const double hi = sensors[k].range().upper_rad / kDeg;
      const JigCalibration& j = (*jig)[k];
      ASSERT_EQ(j.table.size(), j.error_deg.size());
      // Interior points of joints whose grid is wide enough that the ordering
      // rule (true angles a quarter step apart) almost never bites.
      double gap = 1e9;
      for (size_t i = 1; i < j.table.size(); ++i)
        gap = std::min(gap, j.table[i].angle_deg - j.table[i - 1].angle_deg);
      for (size_t i = 0; i < j.table.size(); ++i) {
        const double e = j.error_deg[i];
        // The error is the placement error up to reading noise.
        // (rounding 0.5 count plus 3 sigma of the 16-reading mean's noise).
        const double slope = std::abs(sensors[k].SlopeCountsPerDeg(j.true_angle_deg[i] * kDeg));
        EXPECT_NEAR(e, j.table[i].angle_deg - j.true_angle_deg[i], 2.0 / slope) << j.joint;
        (thumb ? all_thumb2 : all_finger2) += e * e;
        (thumb ? ant : anf)++;
        const double a = j.table[i].angle_deg;
        if (a - lo < 3 * sigma || hi - a < 3 * sigma || gap < 4 * sigma) continue;
        (thumb ? thumb2 : finger2) += e * e;
        (thumb ? nt : nf)++;
      }
    }
  }
  const double finger_rms = std::sqrt(finger2 / nf);
  const double thumb_rms = std::sqrt(thumb2 / nt);
  std::printf(
      "jig RMS, interior: fingers %.3f deg (n=%d, sigma %.1f), thumb %.3f deg (n=%d, sigma %.1f)\n",
      finger_rms, nf, o.finger_placement_sigma_deg, thumb_rms, nt, o.thumb_placement_sigma_deg);
  std::printf("jig RMS, all points: fingers %.3f deg (n=%d), thumb %.3f deg (n=%d)\n",
              std::sqrt(all_finger2 / anf), anf, std::sqrt(all_thumb2 / ant), ant);
  ASSERT_GT(nf, 2000);
  ASSERT_GT(nt, 500);
  EXPECT_NEAR(finger_rms, o.finger_placement_sigma_deg, 0.04 * o.finger_placement_sigma_deg);
  EXPECT_NEAR(thumb_rms, o.thumb_placement_sigma_deg, 0.06 * o.thumb_placement_sigma_deg);
  EXPECT_GT(std::sqrt(all_thumb2 / ant), 1.5 * std::sqrt(all_finger2 / anf));
}

TEST(SimulateJigCalibration, TablesAreMonotonicAndFitTheRobotConfig) {
  for (uint64_t seed = 1; seed <= 100; ++seed) {
    const std::vector<JigCalibration> jig = Jig(seed);
    ASSERT_EQ(jig.size(), BuiltinHand().spec.sensors.size());
    for (const JigCalibration& j : jig) {
      ASSERT_GE(j.table.size(), 3u) << j.joint;
      ASSERT_LE(j.table.size(), 5u) << j.joint;
      const double dir = j.table[1].raw > j.table[0].raw ? 1 : -1;
      for (size_t i = 1; i < j.table.size(); ++i) {
        EXPECT_GT(j.table[i].angle_deg, j.table[i - 1].angle_deg) << j.joint;
        EXPECT_GT(dir * (j.table[i].raw - j.table[i - 1].raw), 0) << j.joint << " seed " << seed;
      }
      for (const CalibrationPoint& p : j.table) {
        EXPECT_EQ(p.raw, std::round(p.raw));
        EXPECT_GE(p.raw, 0);
        EXPECT_LE(p.raw, kRawMax);
      }
    }
  }
  RobotSpec spec = BuiltinHand().spec;
  const std::vector<JigCalibration> jig = Jig(3);
  ASSERT_TRUE(ApplyJigCalibration(jig, &spec).ok());
  for (size_t k = 0; k < spec.sensors.size(); ++k) {
    EXPECT_EQ(spec.sensors[k].manual_calibration.size(), jig[k].table.size());
  }
  std::vector<JigCalibration> unknown = jig;
  unknown[0].joint = "NOPE";
  const absl::Status s = ApplyJigCalibration(unknown, &spec);
  EXPECT_EQ(s.code(), absl::StatusCode::kNotFound);
  EXPECT_NE(s.message().find("NOPE"), std::string::npos);
}

TEST(SimulateJigCalibration, DeterministicAndPerJointStreams) {
  const std::vector<JigCalibration> a = Jig(8), b = Jig(8);
  JigOptions worse_thumb;
  worse_thumb.thumb_placement_sigma_deg = 8;
  const std::vector<JigCalibration> c = Jig(8, worse_thumb);
  bool thumb_changed = false;
  for (size_t k = 0; k < a.size(); ++k) {
    ASSERT_EQ(a[k].table.size(), b[k].table.size());
    for (size_t i = 0; i < a[k].table.size(); ++i) {
      EXPECT_EQ(a[k].table[i].raw, b[k].table[i].raw);
      EXPECT_EQ(a[k].true_angle_deg[i], b[k].true_angle_deg[i]);
      if (a[k].joint.rfind("TH", 0) == 0) {
        thumb_changed = thumb_changed || a[k].table[i].raw != c[k].table[i].raw;
      } else {
        EXPECT_EQ(a[k].table[i].raw, c[k].table[i].raw) << a[k].joint;  // fingers untouched
      }
    }
  }
  EXPECT_TRUE(thumb_changed);
}

}  // namespace
}  // namespace calib::sim
