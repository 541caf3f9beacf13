// Simulated LOOP_CLOSURE motion: the thumb tip held against another
// fingertip (the two fingertip spheres touching) while the pair moves
// through varied poses.
//
// How it is solved: first a pinch pose (multi-start, the solution closest to
// a half-flexed finger and a thumb swung toward the palm). Then the finger
// (the second fingertip's own joints) follows smooth target poses around it
// while the contact normal (from the finger's tip centre to the thumb's, in
// the finger tip's frame) wanders smoothly inside a cone. At each sample
// (sample_rate_hz) a damped least-squares solver (Gauss-Newton/LM over
// mj_jacSite, warm-started from the previous sample) puts the thumb tip
// centre at finger_tip + (r_thumb + r_finger) * normal by moving the thumb
// joints (cheap) and the finger's uncoupled joints (expensive: they leave
// their targets only when the thumb alone cannot reach). Joint limits are
// kept by an active set, and approached smoothly rather than hit: a joint's
// weight grows near its stops (weighted least norm) and the thumb's
// redundancy steers it back through the contact's null space. A motion the
// pair cannot follow is retried with smaller finger motion and normal cone
// (reported as motion_scale). The samples are interpolated by monotone
// cubics (JointTrajectory::FromSamples), so the motion can be evaluated at
// any time and respects joint limits and the J1 <= J2 coupling. Joints
// outside both chains rest at 0 (clamped to their range); the joints the two
// chains share (the wrist) sway slowly, which does not affect the contact.
//
// Measured on the built-in hand (defaults; loop_closure_test): contact error
// at most 0.02 mm anywhere between samples over 40 seeds of th-ff, th-mf,
// th-rf, th-lf; joint accelerations below 30 rad/s^2. The ring finger sits at
// the edge of the thumb's reach, so its motions run at motion_scale 0.25-0.35.
//
// Example:
//   LoopClosureOptions options;  // 60 s
//   absl::StatusOr<LoopClosureMotion> loop =
//       GenerateLoopClosureMotion(composed, "th", "ff", options, /*seed=*/3);
//   Eigen::VectorXd q = loop->trajectory.AnglesAt(1.25);
#ifndef CALIB_CALIB_SIM_LOOP_CLOSURE_H_
#define CALIB_CALIB_SIM_LOOP_CLOSURE_H_

#include <cstdint>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "calib/compose.h"
#include "calib/sim/motion.h"

namespace calib::sim {

struct LoopClosureOptions {
  // Session length.
  double duration_s = 60;
  // Rate at which the contact is solved; the trajectory interpolates.
  double sample_rate_hz = 100;
  // Largest |distance between tip centres - (r1 + r2)| accepted at any
  // sample; a solve ending above it fails generation.
  double contact_tolerance_m = 0.5e-3;
  // Amplitude of the finger's target motion about the pinch pose, as a
  // fraction of each joint's range (clipped to the range).
  double finger_amplitude_fraction = 0.35;
  // Half-angle of the cone the contact normal wanders in.
  double normal_cone_rad = 0.5;
  // Period range of the smooth random motions (sums of sinusoids).
  double min_period_s = 4;
  double max_period_s = 15;
  // Amplitude of the wrist's slow sway, as a fraction of its range.
  double wrist_amplitude_fraction = 0.3;

  // OK, or INVALID_ARGUMENT naming the field, value and rule.
  absl::Status Validate() const;
};

struct LoopClosureMotion {
  JointTrajectory trajectory;  // all sensor joints, spec.sensors order
  // Contact error |d - (r1 + r2)| over the solved samples (metres).
  double max_contact_error_m = 0;
  double rms_contact_error_m = 0;
  // 1, or the factor by which finger_amplitude_fraction and normal_cone_rad
  // were scaled down because the pair could not follow the full motion.
  double motion_scale = 1;
};

// Generates the loop-closure motion for fingertips `thumb_tip` and
// `finger_tip` (spec.fingertips names, e.g. "th", "ff"), deterministic for
// (options, seed). Errors: INVALID_ARGUMENT for invalid options, unknown or
// identical fingertips, or a fingertip with no joint of its own;
// FAILED_PRECONDITION if the pair cannot reach contact (no pinch pose found)
// or contact is lost during the motion (names the time and error).
absl::StatusOr<LoopClosureMotion> GenerateLoopClosureMotion(const ComposedModel& composed,
                                                            absl::string_view thumb_tip,
                                                            absl::string_view finger_tip,
                                                            const LoopClosureOptions& options,
                                                            uint64_t seed);

// Distance between the two fingertip centres minus the sum of their radii
// (metres; negative = interpenetrating) at the sensor-joint pose `angles_rad`.
// `data` must come from composed.model. For checks and tests.
double FingertipGap(const ComposedModel& composed, int thumb_index, int finger_index,
                    const Eigen::VectorXd& angles_rad, mjData* data);

}  // namespace calib::sim

#endif  // CALIB_CALIB_SIM_LOOP_CLOSURE_H_
