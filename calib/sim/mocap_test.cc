#include "calib/sim/mocap.h"

#include <gtest/gtest.h>

#include <Eigen/LU>
#include <cmath>
#include <cstdlib>
#include <string>
#include <vector>

#include "calib/robot_spec_proto.h"

namespace calib::sim {
namespace {

std::string ModelsDir() {
  const char* d = std::getenv("CALIB_MODELS_DIR");
  return d != nullptr && *d != '\0' ? d : "models";
}

const RobotSpec& Spec() {
  static const RobotSpec* spec = [] {
    auto s = RobotSpecFromJsonFile(ModelsDir() + "/shadow_hand/robot.json");
    EXPECT_TRUE(s.ok()) << s.status();
    return new RobotSpec(*s);
  }();
  return *spec;
}

// Markers 10 cm apart moving smoothly by a few cm (model frame, metres):
// a swap ghost then lands on another marker, a far ghost on none.
std::vector<Eigen::Matrix3Xd> Motion(int frames) {
  const int n = static_cast<int>(Spec().markers.size());
  std::vector<Eigen::Matrix3Xd> out(frames, Eigen::Matrix3Xd(3, n));
  for (int f = 0; f < frames; ++f) {
    for (int m = 0; m < n; ++m) {
      const double t = f / 480.0;
      out[f].col(m) = Eigen::Vector3d(0.1 * m + 0.02 * std::sin(t + m), 0.02 * std::cos(1.3 * t),
                                      0.3 + 0.01 * std::sin(0.7 * t + 2 * m));
    }
  }
  return out;
}

struct Fixture {
  std::vector<Eigen::Matrix3Xd> truth_m;
  RigidTransform t;
  MocapObservations obs;
};

constexpr int kFrames = 150000;  // 312 s at 480 Hz
constexpr uint64_t kSeed = 42;

const Fixture& Shared() {
  static const Fixture* fx = [] {
    auto* f = new Fixture;
    f->truth_m = Motion(kFrames);
    f->t = RandomMocapToModel({}, kSeed);
    auto obs = ObserveMarkers(Spec(), f->truth_m, f->t, {}, kSeed);
    EXPECT_TRUE(obs.ok()) << obs.status();
    f->obs = std::move(*obs);
    return f;
  }();
  return *fx;
}

TEST(MocapOptions, ValidateNamesFieldValueAndRule) {
  EXPECT_TRUE(MocapOptions{}.Validate().ok());
  MocapOptions o;
  o.ghost_fraction = 2;
  const absl::Status s = o.Validate();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("MocapOptions.ghost_fraction = 2"), std::string::npos) << s;
  o = {};
  o.occlusion_run_max_frames = 5;
  EXPECT_NE(o.Validate().message().find("occlusion_run_max_frames"), std::string::npos);
  EXPECT_FALSE(ObserveMarkers(Spec(), {Eigen::Matrix3Xd(3, 2)}, {}, {}, 1).ok());  // shape
  ClockOptions c;
  c.sensor_jitter_s = 1e-3;
  EXPECT_NE(c.Validate().message().find("sensor_jitter_s"), std::string::npos);
  EXPECT_FALSE(MakeSessionClocks(-1, {}, 1).ok());
  SiteOptions so;
  so.hand_placed_sigma_m = -1;
  EXPECT_FALSE(PerturbSites(Spec(), so, 1).ok());
}

TEST(RandomMocapToModel, RigidRandomAndAboutAMetreAway) {
  const TransformOptions o;
  for (uint64_t seed = 1; seed <= 50; ++seed) {
    const RigidTransform t = RandomMocapToModel(o, seed);
    EXPECT_LT((t.rotation * t.rotation.transpose() - Eigen::Matrix3d::Identity()).norm(), 1e-12);
    EXPECT_NEAR(t.rotation.determinant(), 1.0, 1e-12);
    EXPECT_GE(t.translation_m.norm(), o.translation_min_m - 1e-12);
    EXPECT_LE(t.translation_m.norm(), o.translation_max_m + 1e-12);
    const Eigen::Vector3d p(0.1, -0.2, 0.3);
    EXPECT_LT((t.Inverse().Apply(t.Apply(p)) - p).norm(), 1e-12);
  }
  EXPECT_GT((RandomMocapToModel(o, 1).rotation - RandomMocapToModel(o, 2).rotation).norm(), 0.1);
}

// Visible samples reprojected into the model frame match the truth up to the
// configured noise; occluded ones are reported as 0.
TEST(ObserveMarkers, ReprojectedVisibleSamplesMatchUpToNoise) {
  const Fixture& fx = Shared();
  const MocapOptions o;
  double sum2[3] = {0, 0, 0}, sum[3] = {0, 0, 0}, worst = 0;
  int64_t n = 0;
  for (int f = 0; f < kFrames; ++f) {
    for (int m = 0; m < fx.obs.position_mm[f].cols(); ++m) {
      const MarkerState s = fx.obs.state[f][m];
      if (s == MarkerState::kOccluded) {
        ASSERT_TRUE(fx.obs.position_mm[f].col(m).isZero());
        continue;
      }
      if (s != MarkerState::kVisible) continue;
      const Eigen::Vector3d model_mm = 1000.0 * fx.t.Apply(fx.obs.position_mm[f].col(m) / 1000.0);
      const Eigen::Vector3d e = model_mm - 1000.0 * fx.truth_m[f].col(m);
      for (int k = 0; k < 3; ++k) {
        sum[k] += e(k);
        sum2[k] += e(k) * e(k);
      }
      worst = std::max(worst, e.cwiseAbs().maxCoeff());
      ++n;
    }
  }
  for (int k = 0; k < 3; ++k) {
    const double sd = std::sqrt(sum2[k] / n);
    std::printf("axis %d: mean %.4f mm, sd %.4f mm (configured %.2f), n=%lld\n", k, sum[k] / n, sd,
                o.noise_mm, static_cast<long long>(n));
    EXPECT_NEAR(sum[k] / n, 0, 0.005);
    EXPECT_NEAR(sd, o.noise_mm, 0.02 * o.noise_mm);
  }
  EXPECT_LT(worst, 7 * o.noise_mm);
}

TEST(ObserveMarkers, OcclusionRatesComeInRunsAndHitTheThumbHarder) {
  const Fixture& fx = Shared();
  const MocapOptions o;
  const int n_markers = static_cast<int>(Spec().markers.size());
  int64_t occ[2] = {0, 0}, total[2] = {0, 0};
  std::vector<int> runs;
  for (int m = 0; m < n_markers; ++m) {
    const int thumb = IsThumbMarker(Spec().markers[m]) ? 1 : 0;
    int run = 0;
    bool touches_start = false;
    for (int f = 0; f < kFrames; ++f) {
      const bool hidden = fx.obs.state[f][m] == MarkerState::kOccluded;
      occ[thumb] += hidden;
      ++total[thumb];
      if (hidden) {
        if (run == 0) touches_start = f == 0;
        ++run;
      } else if (run > 0) {
        if (!touches_start) runs.push_back(run);
        run = 0;
      }
    }
  }
  const double rate = static_cast<double>(occ[0]) / total[0];
  const double thumb_rate = static_cast<double>(occ[1]) / total[1];
  double mean_run = 0;
  for (int r : runs) mean_run += r;
  mean_run /= runs.size();
  std::printf(
      "occlusion: %.4f (configured %.3f), thumb %.4f (configured %.3f); %zu runs, mean %.1f "
      "frames\n",
      rate, o.occlusion_fraction, thumb_rate, o.thumb_occlusion_fraction, runs.size(), mean_run);
  EXPECT_NEAR(rate, o.occlusion_fraction, 0.12 * o.occlusion_fraction);
  EXPECT_NEAR(thumb_rate, o.thumb_occlusion_fraction, 0.18 * o.thumb_occlusion_fraction);
  EXPECT_GT(thumb_rate, 1.5 * rate);
  EXPECT_EQ(total[1], 3LL * kFrames);  // th_prox, th_mid, th_ext
  ASSERT_GT(runs.size(), 1000u);
  for (int r : runs) {
    ASSERT_GE(r, o.occlusion_run_min_frames);
    ASSERT_LE(r, o.occlusion_run_max_frames);
  }
  const double expected_run = 0.5 * (o.occlusion_run_min_frames + o.occlusion_run_max_frames);
  EXPECT_NEAR(mean_run, expected_run, 0.06 * expected_run);
}

TEST(ObserveMarkers, GhostRateAndKinds) {
  const Fixture& fx = Shared();
  const MocapOptions o;
  int64_t visible = 0, ghosts = 0, swaps = 0, far = 0;
  for (int f = 0; f < kFrames; ++f) {
    const Eigen::Matrix3Xd& p = fx.obs.position_mm[f];
    for (int m = 0; m < p.cols(); ++m) {
      const MarkerState s = fx.obs.state[f][m];
      if (s == MarkerState::kOccluded) continue;
      ++visible;
      if (s != MarkerState::kGhost) continue;
      ++ghosts;
      const Eigen::Vector3d model_mm = 1000.0 * fx.t.Apply(p.col(m) / 1000.0);
      const double own = (model_mm - 1000.0 * fx.truth_m[f].col(m)).norm();
      double nearest_other = 1e9;
      for (int k = 0; k < p.cols(); ++k) {
        if (k != m) {
          nearest_other =
              std::min(nearest_other, (model_mm - 1000.0 * fx.truth_m[f].col(k)).norm());
        }
      }
      if (nearest_other < 5 * o.noise_mm) {
        ++swaps;
      } else {
        ++far;
        EXPECT_GE(own, o.ghost_min_offset_mm - 5 * o.noise_mm);
        EXPECT_LE(own, o.ghost_max_offset_mm + 5 * o.noise_mm);
      }
    }
  }
  const double rate = static_cast<double>(ghosts) / visible;
  const double swap_share = static_cast<double>(swaps) / ghosts;
  std::printf(
      "ghosts: %.5f of visible samples (configured %.4f), %lld swaps (share %.3f, "
      "configured %.2f), %lld far\n",
      rate, o.ghost_fraction, static_cast<long long>(swaps), swap_share, o.ghost_swap_share,
      static_cast<long long>(far));
  EXPECT_NEAR(rate, o.ghost_fraction, 0.08 * o.ghost_fraction);
  EXPECT_NEAR(swap_share, o.ghost_swap_share, 0.05);
}

TEST(ObserveMarkers, GhostRunsKeepTheRateAndStickToOneWrongPosition) {
  const std::vector<Eigen::Matrix3Xd> truth = Motion(60000);
  const RigidTransform t = RandomMocapToModel({}, 12);
  MocapOptions o;
  o.ghost_fraction = 0.01;
  o.ghost_run_max_frames = 20;
  auto obs = ObserveMarkers(Spec(), truth, t, o, 12);
  ASSERT_TRUE(obs.ok()) << obs.status();
  int64_t visible = 0, ghosts = 0, abutting = 0;
  std::vector<int> lengths;
  const int n_markers = static_cast<int>(truth[0].cols());
  for (int m = 0; m < n_markers; ++m) {
    int run = 0;
    Eigen::Vector3d first_error;
    for (size_t f = 0; f < truth.size(); ++f) {
      const MarkerState s = obs->state[f][m];
      if (s != MarkerState::kOccluded) ++visible;
      // Where the ghost sits relative to the truth (far) or which marker it
      // copies (swap) stays put within a run, up to noise.
      const Eigen::Vector3d error =
          1000.0 * (t.Apply(obs->position_mm[f].col(m) / 1000.0) - truth[f].col(m));
      if (s == MarkerState::kGhost) {
        ++ghosts;
        // Motion moves the markers < 0.1 mm per frame relative to each
        // other; a larger jump is a new run that abuts the last (rare).
        if (run > 0 && (error - first_error).norm() > 10 * o.noise_mm + 0.1 * run) {
          lengths.push_back(run);
          run = 0;
          ++abutting;
        }
        if (run == 0) first_error = error;
        ++run;
      } else if (run > 0) {
        lengths.push_back(run);
        run = 0;
      }
    }
  }
  const double rate = static_cast<double>(ghosts) / visible;
  double mean = 0;
  for (int l : lengths) {
    EXPECT_LE(l, o.ghost_run_max_frames);
    mean += l;
  }
  mean /= lengths.size();
  std::printf(
      "ghost runs: rate %.5f (configured %.3f), %zu runs (%lld abutting), mean %.2f frames\n", rate,
      o.ghost_fraction, lengths.size(), static_cast<long long>(abutting), mean);
  EXPECT_NEAR(rate, o.ghost_fraction, 0.1 * o.ghost_fraction);
  EXPECT_GT(mean, 8.0);
  EXPECT_LT(abutting, 0.01 * lengths.size() + 3);
}

TEST(ObserveMarkers, DeterministicAndKnobsDoNotReshuffle) {
  const std::vector<Eigen::Matrix3Xd> truth = Motion(20000);
  const RigidTransform t = RandomMocapToModel({}, 5);
  auto a = ObserveMarkers(Spec(), truth, t, {}, 5);
  auto b = ObserveMarkers(Spec(), truth, t, {}, 5);
  MocapOptions more_ghosts;
  more_ghosts.ghost_fraction = 0.05;
  auto c = ObserveMarkers(Spec(), truth, t, more_ghosts, 5);
  auto d = ObserveMarkers(Spec(), truth, t, {}, 6);
  ASSERT_TRUE(a.ok() && b.ok() && c.ok() && d.ok());
  int changed = 0, differs_d = 0;
  for (size_t f = 0; f < truth.size(); ++f) {
    ASSERT_TRUE(a->position_mm[f] == b->position_mm[f]);
    ASSERT_TRUE(a->state[f] == b->state[f]);
    differs_d += !(a->position_mm[f] == d->position_mm[f]);
    for (Eigen::Index m = 0; m < truth[f].cols(); ++m) {
      // Same occlusion, and every sample that is a ghost in neither run is
      // the same bytes.
      ASSERT_EQ(a->state[f][m] == MarkerState::kOccluded, c->state[f][m] == MarkerState::kOccluded);
      if (a->state[f][m] != MarkerState::kGhost && c->state[f][m] != MarkerState::kGhost) {
        ASSERT_TRUE(a->position_mm[f].col(m) == c->position_mm[f].col(m));
      } else {
        ++changed;
      }
    }
  }
  EXPECT_GT(changed, 10000);
  EXPECT_GT(differs_d, 19000);
}

TEST(PerturbSites, SizesAsConfigured) {
  const SiteOptions o;
  double hand2 = 0, ext2 = 0;
  int nh = 0, ne = 0;
  for (uint64_t seed = 1; seed <= 300; ++seed) {
    auto sites = PerturbSites(Spec(), o, seed);
    ASSERT_TRUE(sites.ok());
    ASSERT_EQ(sites->size(), Spec().markers.size());
    for (size_t m = 0; m < sites->size(); ++m) {
      const Eigen::Vector3d d = (*sites)[m] - Spec().markers[m].position_m;
      if (Spec().markers[m].extension.empty()) {
        hand2 += d.squaredNorm();
        nh += 3;
      } else {
        ext2 += d.squaredNorm();
        ne += 3;
      }
    }
  }
  const double hand = std::sqrt(hand2 / nh), ext = std::sqrt(ext2 / ne);
  std::printf(
      "site error per axis: hand-placed %.3f mm (configured %.2f), extension %.4f mm "
      "(configured %.2f)\n",
      1000 * hand, 1000 * o.hand_placed_sigma_m, 1000 * ext, 1000 * o.extension_sigma_m);
  EXPECT_EQ(ne, 300 * 3 * 5);
  EXPECT_NEAR(hand, o.hand_placed_sigma_m, 0.04 * o.hand_placed_sigma_m);
  EXPECT_NEAR(ext, o.extension_sigma_m, 0.08 * o.extension_sigma_m);
  auto a = PerturbSites(Spec(), o, 9), b = PerturbSites(Spec(), o, 9);
  for (size_t m = 0; m < a->size(); ++m) EXPECT_TRUE((*a)[m] == (*b)[m]);
}

TEST(MakeSessionClocks, OffsetJitterAndCounts) {
  const ClockOptions o;
  auto c = MakeSessionClocks(600.0, o, 3);
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(c->sensor.true_time_s.size(), 600000u);
  EXPECT_EQ(c->mocap.true_time_s.size(), 288000u);
  EXPECT_EQ(c->sensor_offset_s, o.sensor_offset_s);
  for (const auto& [stream, offset, jitter] :
       {std::tuple{&c->sensor, o.sensor_offset_s, o.sensor_jitter_s},
        std::tuple{&c->mocap, 0.0, o.mocap_jitter_s}}) {
    double sum = 0, sum2 = 0;
    const size_t n = stream->stamp_s.size();
    for (size_t i = 0; i < n; ++i) {
      const double d = stream->stamp_s[i] - stream->true_time_s[i] - offset;
      sum += d;
      sum2 += d * d;
      if (i > 0) {
        ASSERT_GT(stream->stamp_s[i], stream->stamp_s[i - 1]);
      }
      ASSERT_LE(std::abs(d), 4 * jitter + 1e-12);
    }
    EXPECT_NEAR(sum / n, 0, 0.5e-6);
    EXPECT_NEAR(std::sqrt(sum2 / n), jitter, 0.02 * jitter);
  }
  auto again = MakeSessionClocks(600.0, o, 3);
  EXPECT_TRUE(again->sensor.stamp_s == c->sensor.stamp_s);
  EXPECT_TRUE(again->mocap.stamp_s == c->mocap.stamp_s);
  EXPECT_EQ(MakeSessionClocks(0.01, o, 3)->mocap.true_time_s.size(), 5u);  // 0, 1/480, .. 4/480
}

}  // namespace
}  // namespace calib::sim
