// The motion-capture side of the session simulator: true marker sites, the
// mocap->model transform, what the mocap system reports, and the clocks.
//
// Purpose: produce PhaseSpace-like observations (docs/formats.md §3) of markers
// whose true positions are known, with the defects the engine must survive:
// noise, occlusion in runs (worse on the thumb), ghost markers, an unknown
// rigid transform, perturbed sites (docs/design.md, the gauge trap), and separate
// clocks with a fixed offset.
//
// Units: model-side inputs in metres, seconds; the mocap output in
// MILLIMETRES in the mocap frame, like the real system (the API layer
// converts).
//
// Frames: RigidTransform maps mocap -> model: p_model = rotation * p_mocap +
// translation_m (with p_mocap in metres). Observe emits
// 1000 * Inverse(mocap_to_model).Apply(p_model) plus noise.
//
// Determinism: streams "sites/<id>", "mocap.transform",
// "mocap.noise/<id>", "mocap.occlusion/<id>", "mocap.ghost/<id>",
// "clock.sensor", "clock.mocap" of the seed (rng.h): a marker's occlusion
// pattern does not change when the ghost rate or another marker changes.
//
// Example:
//   auto sites = calib::sim::PerturbSites(spec, {}, seed);
//   calib::sim::RigidTransform t = calib::sim::RandomMocapToModel({}, seed);
//   std::vector<Eigen::Matrix3Xd> model_m = ...;  // per frame, spec marker order
//   auto obs = calib::sim::ObserveMarkers(spec, model_m, t, {}, seed);
//   auto clocks = calib::sim::MakeSessionClocks(600.0, {}, seed);
#ifndef CALIB_CALIB_SIM_MOCAP_H_
#define CALIB_CALIB_SIM_MOCAP_H_

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "calib/robot_spec.h"

namespace calib::sim {

// ---- True sites -------------------------------------------------------------

struct SiteOptions {
  // Per-axis 1-sigma error of a hand-placed marker's measured position.
  double hand_placed_sigma_m = 0.0025;
  // Per-axis 1-sigma error of an extension-tip marker (machined parts).
  double extension_sigma_m = 0.0002;

  absl::Status Validate() const;
};

// True site positions in each marker's body frame, in spec.markers order:
// the measured position_m plus an isotropic Gaussian error (extension-tip
// markers, MarkerSpec::extension non-empty, use extension_sigma_m).
absl::StatusOr<std::vector<Eigen::Vector3d>> PerturbSites(const RobotSpec& spec,
                                                          const SiteOptions& options,
                                                          uint64_t seed);

// ---- Mocap -> model transform -----------------------------------------------

struct RigidTransform {
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation_m = Eigen::Vector3d::Zero();

  Eigen::Vector3d Apply(const Eigen::Vector3d& p_m) const { return rotation * p_m + translation_m; }
  RigidTransform Inverse() const {
    RigidTransform inv;
    inv.rotation = rotation.transpose();
    inv.translation_m = -(inv.rotation * translation_m);
    return inv;
  }
};

struct TransformOptions {
  // Rotation uniform over SO(3); translation in a uniform random direction
  // with length uniform in [min, max].
  double translation_min_m = 0.5;
  double translation_max_m = 1.5;

  absl::Status Validate() const;
};

RigidTransform RandomMocapToModel(const TransformOptions& options, uint64_t seed);

// ---- Observation model ------------------------------------------------------

struct MocapOptions {
  // Per-axis Gaussian noise, 1 sigma, millimetres.
  double noise_mm = 0.5;
  // Long-run fraction of samples occluded: ordinary markers, and thumb
  // markers (id or body starting with "th", case-insensitive).
  double occlusion_fraction = 0.05;
  double thumb_occlusion_fraction = 0.12;
  // Occlusion runs last a uniform number of frames in [min, max]; visible
  // runs between them are geometric with the mean that gives the fraction.
  int occlusion_run_min_frames = 10;
  int occlusion_run_max_frames = 200;
  // Fraction of VISIBLE samples reported as ghosts; of those, the share that
  // are swaps (the marker reports another visible marker's position) rather
  // than a point far away (uniform direction, distance uniform in
  // [ghost_min_offset_mm, ghost_max_offset_mm] from the true position). A
  // swap needs another visible marker in the frame, else it is a far ghost.
  double ghost_fraction = 0.002;
  double ghost_swap_share = 0.3;
  double ghost_min_offset_mm = 30.0;
  double ghost_max_offset_mm = 300.0;
  // A ghost lasts a uniform number of frames in [1, ghost_run_max_frames],
  // keeping its kind and its partner or offset (a tracker that has swapped
  // two ids stays swapped for a while); it ends early when the marker (or
  // the swap partner) is occluded. Runs start at the rate that keeps
  // ghost_fraction. 1: every ghost is a single sample.
  int ghost_run_max_frames = 1;

  absl::Status Validate() const;
};

enum class MarkerState : uint8_t {
  kVisible = 0,   // true position + noise
  kOccluded = 1,  // not seen: position reported as 0, cond <= 0
  kGhost = 2,     // seen (cond > 0) but at a wrong position
};

// What the mocap system reports, plus the per-sample truth of what happened.
struct MocapObservations {
  // Per frame: 3 x markers, millimetres, mocap frame (0 where occluded).
  std::vector<Eigen::Matrix3Xd> position_mm;
  // Per frame, per marker (spec order).
  std::vector<std::vector<MarkerState>> state;
};

// model_positions_m[f] is 3 x spec.markers.size(): true marker positions in
// the model frame at frame f. InvalidArgument on bad options or shapes.
absl::StatusOr<MocapObservations> ObserveMarkers(
    const RobotSpec& spec, const std::vector<Eigen::Matrix3Xd>& model_positions_m,
    const RigidTransform& mocap_to_model, const MocapOptions& options, uint64_t seed);

// True iff the marker counts as a thumb marker for occlusion.
bool IsThumbMarker(const MarkerSpec& marker);

// ---- Clocks -----------------------------------------------------------------

struct ClockOptions {
  double sensor_rate_hz = 1000.0;
  double mocap_rate_hz = 480.0;
  // Constant offset of the sensor clock from the mocap clock:
  // sensor_stamp = true_time + offset_s + jitter.
  double sensor_offset_s = 0.008;
  // Per-sample timestamp jitter, 1 sigma (Gaussian, truncated at 4 sigma so
  // stamps stay strictly increasing).
  double sensor_jitter_s = 50e-6;
  double mocap_jitter_s = 50e-6;

  absl::Status Validate() const;
};

struct StreamClock {
  // When sample i was physically taken (the time the motion is evaluated
  // at): i / rate_hz, from 0.
  std::vector<double> true_time_s;
  // What the stream's own clock stamps on it.
  std::vector<double> stamp_s;
};

struct SessionClocks {
  StreamClock sensor;
  StreamClock mocap;
  double sensor_offset_s = 0;  // the truth: sensor clock - mocap clock
};

// Both streams over [0, duration_s): sample i >= 0 exists iff
// i / rate_hz < duration_s. InvalidArgument on bad options or duration <= 0.
absl::StatusOr<SessionClocks> MakeSessionClocks(double duration_s, const ClockOptions& options,
                                                uint64_t seed);

}  // namespace calib::sim

#endif  // CALIB_CALIB_SIM_MOCAP_H_
