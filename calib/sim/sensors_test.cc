#include "calib/sim/sensors.h"

#include <gtest/gtest.h>

#include <Eigen/QR>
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

std::vector<TrueSensor> Make(uint64_t seed, const TrueSensorOptions& o = {}) {
  auto s = MakeTrueSensors(BuiltinHand().spec, BuiltinHand().ranges, o, seed);
  EXPECT_TRUE(s.ok()) << s.status();
  return *s;
}

TEST(TrueSensorOptions, ValidateNamesFieldValueAndRule) {
  EXPECT_TRUE(TrueSensorOptions{}.Validate().ok());
  TrueSensorOptions o;
  o.noise_counts = -1;
  const absl::Status s = o.Validate();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("noise_counts = -1"), std::string::npos) << s;
  EXPECT_NE(s.message().find(">= 0"), std::string::npos) << s;
  o = {};
  o.spike_max_counts = 10;
  EXPECT_NE(o.Validate().message().find("spike_max_counts"), std::string::npos);
  EXPECT_FALSE(MakeTrueSensors(BuiltinHand().spec, {}, {}, 1).ok());  // ranges missing
}

TEST(TrueSensor, CurvesStayInsideTheAdcAndAreStrictlyMonotonic) {
  for (bool follow : {true, false}) {
    TrueSensorOptions o;
    o.follow_spec_tables = follow;
    for (uint64_t seed = 1; seed <= 20; ++seed) {
      for (const TrueSensor& s : Make(seed, o)) {
        const double sign = s.SlopeCountsPerDeg(s.range().lower_rad) > 0 ? 1 : -1;
        double prev = s.RawFromAngle(s.range().lower_rad);
        for (int i = 0; i <= 400; ++i) {
          const double a =
              s.range().lower_rad + (s.range().upper_rad - s.range().lower_rad) * i / 400;
          const double r = s.RawFromAngle(a);
          ASSERT_GE(r, o.raw_margin_counts - 1e-6) << s.joint();
          ASSERT_LE(r, kRawMax - o.raw_margin_counts + 1e-6) << s.joint();
          ASSERT_GT(sign * s.SlopeCountsPerDeg(a), 0.5) << s.joint() << " at " << a;
          if (i > 0) {
            ASSERT_GT(sign * (r - prev), 0) << s.joint();
          }
          prev = r;
        }
      }
    }
  }
}

TEST(TrueSensor, AngleFromRawInvertsRawFromAngle) {
  for (const TrueSensor& s : Make(7)) {
    const double lo = s.range().lower_rad - 25 * kDeg;
    const double hi = s.range().upper_rad + 25 * kDeg;
    for (int i = 0; i <= 200; ++i) {
      const double a = lo + (hi - lo) * i / 200;
      EXPECT_NEAR(s.AngleFromRaw(s.RawFromAngle(a)), a, 1e-9) << s.joint();
    }
    // Beyond the exact domain it still answers, monotonically.
    const double r_far = s.RawFromAngle(s.range().upper_rad + 60 * kDeg);
    EXPECT_GT(s.AngleFromRaw(r_far), s.range().upper_rad + 30 * kDeg - 1e-9) << s.joint();
  }
}

TEST(TrueSensor, TruthLiesNearTheSpecTableButNotOnIt) {
  double sum2 = 0;
  int n = 0;
  for (uint64_t seed = 1; seed <= 30; ++seed) {
    const std::vector<TrueSensor> sensors = Make(seed);
    for (size_t i = 0; i < sensors.size(); ++i) {
      for (const CalibrationPoint& p : BuiltinHand().spec.sensors[i].manual_calibration) {
        const double e = sensors[i].AngleFromRaw(p.raw) / kDeg - p.angle_deg;
        sum2 += e * e;
        ++n;
      }
    }
  }
  const double rms = std::sqrt(sum2 / n);
  // Offset 1.5 deg, gain 2 % of up to ~60 deg from the middle, fit residual.
  EXPECT_GT(rms, 0.8);
  EXPECT_LT(rms, 4.0);
}

TEST(TrueSensor, HallCurveIsNonlinearAndNotThePapersRationalModel) {
  const std::vector<TrueSensor> sensors = Make(3);
  int halls = 0;
  for (const TrueSensor& s : sensors) {
    if (s.kind() != SensorKind::kHall) continue;
    ++halls;
    // Dense (raw, angle) samples of the true curve.
    const int n = 200;
    Eigen::VectorXd x(n), q(n);
    for (int i = 0; i < n; ++i) {
      q(i) = s.range().lower_rad + (s.range().upper_rad - s.range().lower_rad) * i / (n - 1);
      x(i) = s.RawFromAngle(q(i));
    }
    // Clearly not affine: deviation from the best line in degrees.
    Eigen::MatrixXd a(n, 2);
    a.col(0).setOnes();
    a.col(1) = x;
    const Eigen::VectorXd line = a.colPivHouseholderQr().solve(q);
    EXPECT_GT((a * line - q).cwiseAbs().maxCoeff() / kDeg, 0.5) << s.joint();
    // Not exactly q = P3(xh) / (xh^2 + q1 xh + q2): the equation error
    // q xh^2 = P3(xh) - q (q1 xh + q2) is linear in the 6 coefficients and
    // would vanish for a member of the family.
    const Eigen::VectorXd xh =
        (x.array() - x.mean()) / std::sqrt((x.array() - x.mean()).square().mean());
    Eigen::MatrixXd b(n, 6);
    b.col(0) = xh.array().cube();
    b.col(1) = xh.array().square();
    b.col(2) = xh;
    b.col(3).setOnes();
    b.col(4) = -(q.array() * xh.array());
    b.col(5) = -q;
    const Eigen::VectorXd rhs = q.array() * xh.array().square();
    const Eigen::VectorXd coef = b.colPivHouseholderQr().solve(rhs);
    EXPECT_GT((b * coef - rhs).norm() / rhs.norm(), 1e-6) << s.joint();
  }
  EXPECT_EQ(halls, 6);
}

TEST(TrueSensor, ReadsAreNoisyQuantisedAndClamped) {
  const TrueSensor s = Make(5)[3];
  TrueSensorOptions o;
  std::mt19937_64 rng(11);
  const double a = 0.5 * (s.range().lower_rad + s.range().upper_rad);
  const double expected = s.RawFromAngle(a);
  double sum = 0, sum2 = 0;
  const int n = 200000;
  int spikes = 0;
  for (int i = 0; i < n; ++i) {
    bool spike = false;
    const int r = s.Read(a, rng, &spike);
    if (spike) {
      ++spikes;
      continue;
    }
    sum += r - expected;
    sum2 += (r - expected) * (r - expected);
  }
  const int m = n - spikes;
  const double mean = sum / m;
  const double sd = std::sqrt(sum2 / m - mean * mean);
  EXPECT_NEAR(mean, 0, 0.05);
  // Gaussian noise plus the rounding's uniform 1/12 count^2.
  EXPECT_NEAR(sd, std::sqrt(o.noise_counts * o.noise_counts + 1.0 / 12), 0.03);
  EXPECT_EQ(s.Read(s.range().upper_rad + 10.0, rng) % kRawMax, 0);  // clamped to 0 or 4095
}

TEST(SimulateSensorStream, SpikeRateIsAsConfiguredAndSpikesAreLarge) {
  const std::vector<TrueSensor> sensors = Make(9);
  const int samples = 100000;
  Eigen::MatrixXd angles(sensors.size(), samples);
  for (size_t i = 0; i < sensors.size(); ++i) {
    const JointInterval& r = sensors[i].range();
    for (int j = 0; j < samples; ++j) {
      angles(i, j) = r.lower_rad + (r.upper_rad - r.lower_rad) * (0.5 + 0.45 * std::sin(j * 1e-3));
    }
  }
  Eigen::Matrix<uint16_t, Eigen::Dynamic, Eigen::Dynamic> raw;
  SensorStreamTruth truth;
  ASSERT_TRUE(SimulateSensorStream(sensors, angles, 77, &raw, &truth).ok());
  const double expected = 1e-4 * samples * sensors.size();  // 240
  EXPECT_NEAR(truth.spikes.size(), expected, 0.25 * expected);
  for (const auto& [j, i] : truth.spikes) {
    const double dev = std::abs(raw(i, j) - sensors[i].RawFromAngle(angles(i, j)));
    const bool clamped = raw(i, j) == 0 || raw(i, j) == kRawMax;
    EXPECT_TRUE(dev > 290 || clamped) << sensors[i].joint() << " sample " << j;
  }
  // Non-spike samples are within noise.
  int big = 0;
  for (Eigen::Index i = 0; i < raw.rows(); ++i) {
    for (Eigen::Index j = 0; j < raw.cols(); ++j) {
      if (std::abs(raw(i, j) - sensors[i].RawFromAngle(angles(i, j))) > 12) ++big;
    }
  }
  EXPECT_EQ(big, static_cast<int>(truth.spikes.size()));
}

TEST(SimulateSensorStream, DeterministicAndKnobsDoNotReshuffle) {
  const std::vector<TrueSensor> a = Make(4);
  const std::vector<TrueSensor> b = Make(4);
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].RawFromAngle(0.3), b[i].RawFromAngle(0.3));
  }
  const std::vector<TrueSensor> c = Make(5);
  EXPECT_NE(a[3].RawFromAngle(0.3), c[3].RawFromAngle(0.3));

  Eigen::MatrixXd angles = Eigen::MatrixXd::Constant(a.size(), 5000, 0.2);
  Eigen::Matrix<uint16_t, Eigen::Dynamic, Eigen::Dynamic> r1, r2, r3;
  SensorStreamTruth t3;
  ASSERT_TRUE(SimulateSensorStream(a, angles, 1, &r1).ok());
  ASSERT_TRUE(SimulateSensorStream(b, angles, 1, &r2).ok());
  EXPECT_TRUE(r1 == r2);
  // More spikes: every non-spike sample stays exactly as it was.
  TrueSensorOptions spiky;
  spiky.spike_probability = 0.01;
  ASSERT_TRUE(SimulateSensorStream(Make(4, spiky), angles, 1, &r3, &t3).ok());
  EXPECT_GT(t3.spikes.size(), 500u);
  int changed = 0;
  for (Eigen::Index i = 0; i < r1.rows(); ++i) {
    for (Eigen::Index j = 0; j < r1.cols(); ++j) changed += r1(i, j) != r3(i, j);
  }
  EXPECT_LE(changed, static_cast<int>(t3.spikes.size()));
}

TEST(TrueSensor, RandomCurvesHaveShadowLikeSlopesOfBothSigns) {
  TrueSensorOptions o;
  o.follow_spec_tables = false;
  int neg = 0, pos = 0;
  for (uint64_t seed = 1; seed <= 10; ++seed) {
    for (const TrueSensor& s : Make(seed, o)) {
      if (s.kind() != SensorKind::kPotentiometer) continue;
      const double k = s.SlopeCountsPerDeg(0);
      (k < 0 ? neg : pos)++;
      const double span_deg = (s.range().upper_rad - s.range().lower_rad) / kDeg;
      // 31 counts/deg unless the range would not fit in the ADC.
      if (span_deg * 31 * 1.2 < kRawMax - 120) {
        EXPECT_NEAR(std::abs(k), 31, 31 * 0.2) << s.joint();
      }
    }
  }
  EXPECT_GT(neg, 40);
  EXPECT_GT(pos, 40);
}

TEST(TrueSensor, DenseTableCoversTheRange) {
  const TrueSensor s = Make(2)[0];
  const std::vector<CalibrationPoint> t = s.Table(0.25);
  ASSERT_GE(t.size(), 3u);
  EXPECT_DOUBLE_EQ(t.front().angle_deg, s.range().lower_rad / kDeg);
  EXPECT_DOUBLE_EQ(t.back().angle_deg, s.range().upper_rad / kDeg);
  for (size_t i = 1; i < t.size(); ++i) {
    EXPECT_GT(t[i].angle_deg, t[i - 1].angle_deg);
    EXPECT_LE(t[i].angle_deg - t[i - 1].angle_deg, 0.25 + 1e-9);
    EXPECT_NEAR(t[i].raw, s.RawFromAngle(t[i].angle_deg * kDeg), 1e-9);
  }
}

}  // namespace
}  // namespace calib::sim
