#include "calib/sim/mocap.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cctype>
#include <cmath>
#include <random>

#include "absl/strings/str_format.h"
#include "calib/sim/rng.h"

namespace calib::sim {
namespace {

absl::Status Bad(const char* type, const char* field, double value, const char* rule) {
  return absl::InvalidArgumentError(absl::StrFormat("%s.%s = %g: %s", type, field, value, rule));
}

bool Finite(double v) { return std::isfinite(v); }

bool StartsWithTh(const std::string& s) {
  return s.size() >= 2 && std::tolower(static_cast<unsigned char>(s[0])) == 't' &&
         std::tolower(static_cast<unsigned char>(s[1])) == 'h';
}

Eigen::Vector3d Gaussian3(std::mt19937_64& rng) {
  const double x = Gaussian(rng);
  const double y = Gaussian(rng);
  const double z = Gaussian(rng);
  return {x, y, z};
}

Eigen::Vector3d UnitVector(std::mt19937_64& rng) {
  for (;;) {
    const Eigen::Vector3d v = Gaussian3(rng);
    if (v.norm() > 1e-6) return v.normalized();
  }
}

// Occlusion mask of one marker over n frames: alternating runs, occluded
// ones uniform in [min, max] frames, visible ones geometric with the mean
// that makes the long-run occluded share `fraction`. The process starts well
// before frame 0 so frame 0 sees it in its stationary state.
std::vector<uint8_t> OcclusionMask(int n, double fraction, int run_min, int run_max,
                                   std::mt19937_64& rng) {
  std::vector<uint8_t> mask(n, 0);
  if (fraction <= 0 || n == 0) return mask;
  const double mean_occluded = 0.5 * (run_min + run_max);
  const double mean_visible = std::max(1.0, mean_occluded * (1.0 - fraction) / fraction);
  const double p = 1.0 / mean_visible;
  const double log_q = std::log1p(-std::min(p, 1.0 - 1e-12));
  const int64_t warmup = static_cast<int64_t>(4.0 * (mean_occluded + mean_visible));
  int64_t t = -warmup;
  while (t < n) {
    // Visible run: geometric on {1, 2, ...} with mean mean_visible.
    const double u = Uniform01(rng);
    const int64_t visible =
        p >= 1.0 ? 1 : 1 + static_cast<int64_t>(std::floor(std::log1p(-u) / log_q));
    t += visible;
    const int64_t occluded = UniformInt(rng, run_min, run_max);
    for (int64_t f = std::max<int64_t>(t, 0); f < std::min<int64_t>(t + occluded, n); ++f) {
      mask[f] = 1;
    }
    t += occluded;
  }
  return mask;
}

// A ghost in progress on one marker.
struct GhostRun {
  int remaining = 0;  // frames still to come, this one included
  int partner = -1;   // swap: the marker whose position is reported
  Eigen::Vector3d offset_mm = Eigen::Vector3d::Zero();  // far ghost
};

}  // namespace

absl::Status SiteOptions::Validate() const {
  if (!Finite(hand_placed_sigma_m) || hand_placed_sigma_m < 0 || hand_placed_sigma_m > 0.05)
    return Bad("SiteOptions", "hand_placed_sigma_m", hand_placed_sigma_m, "must be in [0, 0.05]");
  if (!Finite(extension_sigma_m) || extension_sigma_m < 0 || extension_sigma_m > 0.05)
    return Bad("SiteOptions", "extension_sigma_m", extension_sigma_m, "must be in [0, 0.05]");
  return absl::OkStatus();
}

absl::StatusOr<std::vector<Eigen::Vector3d>> PerturbSites(const RobotSpec& spec,
                                                          const SiteOptions& options,
                                                          uint64_t seed) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  std::vector<Eigen::Vector3d> out;
  out.reserve(spec.markers.size());
  for (const MarkerSpec& m : spec.markers) {
    std::mt19937_64 rng = MakeRng(seed, "sites/" + m.id);
    const double sigma =
        m.extension.empty() ? options.hand_placed_sigma_m : options.extension_sigma_m;
    out.push_back(m.position_m + sigma * Gaussian3(rng));
  }
  return out;
}

absl::Status TransformOptions::Validate() const {
  if (!Finite(translation_min_m) || translation_min_m < 0)
    return Bad("TransformOptions", "translation_min_m", translation_min_m, "must be >= 0");
  if (!Finite(translation_max_m) || translation_max_m < translation_min_m)
    return Bad("TransformOptions", "translation_max_m", translation_max_m,
               "must be >= translation_min_m");
  return absl::OkStatus();
}

RigidTransform RandomMocapToModel(const TransformOptions& options, uint64_t seed) {
  std::mt19937_64 rng = MakeRng(seed, "mocap.transform");
  // A normalised 4D Gaussian is a uniform unit quaternion: uniform on SO(3).
  Eigen::Vector4d q;
  do {
    q = Eigen::Vector4d(Gaussian(rng), Gaussian(rng), Gaussian(rng), Gaussian(rng));
  } while (q.norm() < 1e-6);
  q.normalize();
  RigidTransform t;
  t.rotation = Eigen::Quaterniond(q(0), q(1), q(2), q(3)).toRotationMatrix();
  const Eigen::Vector3d dir = UnitVector(rng);
  t.translation_m = dir * Uniform(rng, options.translation_min_m, options.translation_max_m);
  return t;
}

absl::Status MocapOptions::Validate() const {
  const char* k = "MocapOptions";
  if (!Finite(noise_mm) || noise_mm < 0) return Bad(k, "noise_mm", noise_mm, "must be >= 0");
  if (!Finite(occlusion_fraction) || occlusion_fraction < 0 || occlusion_fraction > 0.9)
    return Bad(k, "occlusion_fraction", occlusion_fraction, "must be in [0, 0.9]");
  if (!Finite(thumb_occlusion_fraction) || thumb_occlusion_fraction < 0 ||
      thumb_occlusion_fraction > 0.9)
    return Bad(k, "thumb_occlusion_fraction", thumb_occlusion_fraction, "must be in [0, 0.9]");
  if (occlusion_run_min_frames < 1)
    return Bad(k, "occlusion_run_min_frames", occlusion_run_min_frames, "must be >= 1");
  if (occlusion_run_max_frames < occlusion_run_min_frames)
    return Bad(k, "occlusion_run_max_frames", occlusion_run_max_frames,
               "must be >= occlusion_run_min_frames");
  if (!Finite(ghost_fraction) || ghost_fraction < 0 || ghost_fraction > 0.5)
    return Bad(k, "ghost_fraction", ghost_fraction, "must be in [0, 0.5]");
  if (!Finite(ghost_swap_share) || ghost_swap_share < 0 || ghost_swap_share > 1)
    return Bad(k, "ghost_swap_share", ghost_swap_share, "must be in [0, 1]");
  if (!Finite(ghost_min_offset_mm) || ghost_min_offset_mm < 0)
    return Bad(k, "ghost_min_offset_mm", ghost_min_offset_mm, "must be >= 0");
  if (!Finite(ghost_max_offset_mm) || ghost_max_offset_mm < ghost_min_offset_mm)
    return Bad(k, "ghost_max_offset_mm", ghost_max_offset_mm, "must be >= ghost_min_offset_mm");
  if (ghost_run_max_frames < 1 || ghost_run_max_frames > 100000)
    return Bad(k, "ghost_run_max_frames", ghost_run_max_frames, "must be in [1, 100000]");
  return absl::OkStatus();
}

bool IsThumbMarker(const MarkerSpec& marker) {
  return StartsWithTh(marker.id) || StartsWithTh(marker.body);
}

absl::StatusOr<MocapObservations> ObserveMarkers(
    const RobotSpec& spec, const std::vector<Eigen::Matrix3Xd>& model_positions_m,
    const RigidTransform& mocap_to_model, const MocapOptions& options, uint64_t seed) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  const int n_markers = static_cast<int>(spec.markers.size());
  const int n_frames = static_cast<int>(model_positions_m.size());
  for (int f = 0; f < n_frames; ++f) {
    if (model_positions_m[f].cols() != n_markers) {
      return absl::InvalidArgumentError(
          absl::StrFormat("ObserveMarkers: frame %d has %d marker columns, the robot has %d", f,
                          model_positions_m[f].cols(), n_markers));
    }
  }
  // Occlusion first, for all markers: a swap ghost needs to know who is seen.
  std::vector<std::vector<uint8_t>> occluded(n_markers);
  std::vector<std::mt19937_64> noise_rng, ghost_rng;
  for (int m = 0; m < n_markers; ++m) {
    const MarkerSpec& marker = spec.markers[m];
    std::mt19937_64 occ_rng = MakeRng(seed, "mocap.occlusion/" + marker.id);
    const double fraction =
        IsThumbMarker(marker) ? options.thumb_occlusion_fraction : options.occlusion_fraction;
    occluded[m] = OcclusionMask(n_frames, fraction, options.occlusion_run_min_frames,
                                options.occlusion_run_max_frames, occ_rng);
    noise_rng.push_back(MakeRng(seed, "mocap.noise/" + marker.id));
    ghost_rng.push_back(MakeRng(seed, "mocap.ghost/" + marker.id));
  }

  const RigidTransform model_to_mocap = mocap_to_model.Inverse();
  MocapObservations obs;
  obs.position_mm.resize(n_frames);
  obs.state.resize(n_frames);
  std::vector<int> seen;
  Eigen::Matrix3Xd true_mm(3, n_markers);
  std::vector<GhostRun> runs(n_markers);
  // Runs of mean length (1 + max) / 2 starting at this rate cover
  // ghost_fraction of the visible samples (to first order in the rate).
  const double start_probability =
      options.ghost_fraction / (0.5 * (1.0 + options.ghost_run_max_frames));
  for (int f = 0; f < n_frames; ++f) {
    for (int m = 0; m < n_markers; ++m) {
      true_mm.col(m) = 1000.0 * model_to_mocap.Apply(model_positions_m[f].col(m));
    }
    seen.clear();
    for (int m = 0; m < n_markers; ++m) {
      if (!occluded[m][f]) seen.push_back(m);
    }
    Eigen::Matrix3Xd& out = obs.position_mm[f];
    out.setZero(3, n_markers);
    std::vector<MarkerState>& state = obs.state[f];
    state.assign(n_markers, MarkerState::kVisible);
    for (int m = 0; m < n_markers; ++m) {
      // Fixed draws per sample whatever happens, so one knob's change leaves
      // every other stream (and this one's later samples) as they were.
      const Eigen::Vector3d noise = options.noise_mm * Gaussian3(noise_rng[m]);
      std::mt19937_64& g = ghost_rng[m];
      const double u_ghost = Uniform01(g);
      const double u_kind = Uniform01(g);
      const Eigen::Vector3d dir = Gaussian3(g);
      const double u_dist = Uniform01(g);
      const double u_pick = Uniform01(g);
      const double u_len = Uniform01(g);
      GhostRun& run = runs[m];
      if (occluded[m][f]) {
        state[m] = MarkerState::kOccluded;
        run.remaining = 0;
        continue;
      }
      out.col(m) = true_mm.col(m) + noise;
      if (run.remaining > 0 && run.partner >= 0 && occluded[run.partner][f]) run.remaining = 0;
      if (run.remaining == 0) {
        if (u_ghost >= start_probability) continue;
        // A new ghost run.
        run.remaining = 1 + std::min(static_cast<int>(u_len * options.ghost_run_max_frames),
                                     options.ghost_run_max_frames - 1);
        run.partner = -1;
        if (u_kind < options.ghost_swap_share && seen.size() > 1) {
          // Another seen marker (the tracker mixed their ids up), uniform
          // over the seen markers other than m (seen is sorted).
          const int n_others = static_cast<int>(seen.size()) - 1;
          const int pick = std::min(static_cast<int>(u_pick * n_others), n_others - 1);
          const int pos_m =
              static_cast<int>(std::lower_bound(seen.begin(), seen.end(), m) - seen.begin());
          run.partner = seen[pick < pos_m ? pick : pick + 1];
        } else {
          const double norm = dir.norm();
          const Eigen::Vector3d unit =
              norm > 1e-9 ? Eigen::Vector3d(dir / norm) : Eigen::Vector3d::UnitX();
          run.offset_mm = (options.ghost_min_offset_mm +
                           (options.ghost_max_offset_mm - options.ghost_min_offset_mm) * u_dist) *
                          unit;
        }
      }
      --run.remaining;
      state[m] = MarkerState::kGhost;
      out.col(m) = run.partner >= 0 ? Eigen::Vector3d(true_mm.col(run.partner) + noise)
                                    : Eigen::Vector3d(true_mm.col(m) + run.offset_mm + noise);
    }
  }
  return obs;
}

absl::Status ClockOptions::Validate() const {
  const char* k = "ClockOptions";
  if (!Finite(sensor_rate_hz) || sensor_rate_hz <= 0)
    return Bad(k, "sensor_rate_hz", sensor_rate_hz, "must be > 0");
  if (!Finite(mocap_rate_hz) || mocap_rate_hz <= 0)
    return Bad(k, "mocap_rate_hz", mocap_rate_hz, "must be > 0");
  if (!Finite(sensor_offset_s) || std::abs(sensor_offset_s) > 10)
    return Bad(k, "sensor_offset_s", sensor_offset_s, "must be in [-10, 10]");
  // 4-sigma truncation on both neighbours: 8 sigma below one period keeps
  // the stamps strictly increasing.
  if (!Finite(sensor_jitter_s) || sensor_jitter_s < 0 || 8 * sensor_jitter_s >= 1 / sensor_rate_hz)
    return Bad(k, "sensor_jitter_s", sensor_jitter_s, "must be >= 0 and < period / 8");
  if (!Finite(mocap_jitter_s) || mocap_jitter_s < 0 || 8 * mocap_jitter_s >= 1 / mocap_rate_hz)
    return Bad(k, "mocap_jitter_s", mocap_jitter_s, "must be >= 0 and < period / 8");
  return absl::OkStatus();
}

namespace {

StreamClock MakeClock(double duration_s, double rate_hz, double offset_s, double jitter_s,
                      std::mt19937_64& rng) {
  StreamClock c;
  const int64_t n = static_cast<int64_t>(std::ceil(duration_s * rate_hz - 1e-9));
  c.true_time_s.reserve(n);
  c.stamp_s.reserve(n);
  for (int64_t i = 0; i < n; ++i) {
    const double t = static_cast<double>(i) / rate_hz;
    double z;
    do {
      z = Gaussian(rng);
    } while (std::abs(z) > 4.0);
    c.true_time_s.push_back(t);
    c.stamp_s.push_back(t + offset_s + jitter_s * z);
  }
  return c;
}

}  // namespace

absl::StatusOr<SessionClocks> MakeSessionClocks(double duration_s, const ClockOptions& options,
                                                uint64_t seed) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (!Finite(duration_s) || duration_s <= 0 || duration_s > 86400) {
    return absl::InvalidArgumentError(
        absl::StrFormat("MakeSessionClocks: duration_s = %g: must be in (0, 86400]", duration_s));
  }
  SessionClocks c;
  std::mt19937_64 sensor_rng = MakeRng(seed, "clock.sensor");
  std::mt19937_64 mocap_rng = MakeRng(seed, "clock.mocap");
  c.sensor = MakeClock(duration_s, options.sensor_rate_hz, options.sensor_offset_s,
                       options.sensor_jitter_s, sensor_rng);
  c.mocap = MakeClock(duration_s, options.mocap_rate_hz, 0.0, options.mocap_jitter_s, mocap_rng);
  c.sensor_offset_s = options.sensor_offset_s;
  return c;
}

}  // namespace calib::sim
