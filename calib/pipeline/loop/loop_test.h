// The fingertip loop test (paper IV-A): how well a calibration reproduces a
// loop-closure session, in which the thumb tip was held against another
// fingertip while the pair moved around.
//
// Purpose: the test needs no mocap at all, so it judges a calibration on
// evidence the calibration was not fitted to (the markers). If the sensors'
// angles are right, forward kinematics puts the two fingertip spheres in
// contact at every frame: ||c_thumb - c_finger|| = r_thumb + r_finger, with
// the centres the compiled fingertip sites ("fingertip:<name>"). The error
// reported is |that distance - (r_thumb + r_finger)| per frame. (The paper
// measured point sites at the tips, so a rolling contact showed up as error;
// the sphere model does not have that artefact.)
//
// Method: the sensor stream is resampled at the mocap timestamps (shifted by
// the clock offset; the mocap positions themselves are unused), each raw value
// goes through the joint's calibration, and FK gives the tip centres. Only the
// joints moving either fingertip are read; every other joint stays at the
// model's qpos0, which cannot change the two tips' distance.
//
// Example:
//   absl::StatusOr<LoopTestStats> s = RunLoopTest(kin, loop_session, calibration,
//                                                 {.clock_offset_s = 0.008});
//   if (s.ok()) printf("%s-%s: median %.2f mm\n", s->thumb.c_str(), s->finger.c_str(),
//                      1e3 * s->median_m);
#ifndef CALIB_CALIB_PIPELINE_LOOP_LOOP_TEST_H_
#define CALIB_CALIB_PIPELINE_LOOP_LOOP_TEST_H_

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "calib/pipeline/hand_kinematics.h"
#include "calib/pipeline/joint_calibration.h"
#include "calib/pipeline/session_data.h"

namespace calib::pipeline {

struct LoopTestOptions {
  // Sensor clock minus mocap clock, seconds (finite): the sensor stream is
  // read at mocap_timestamp + clock_offset_s (align/clock_offset.h estimates
  // it from the tracking session).
  double clock_offset_s = 0;
  // 0 = every frame within the sensor stream's span; else at most this many,
  // evenly strided over them (>= 0). A 480 Hz session is heavily
  // oversampled for this test, so a few thousand frames give the same figures.
  int max_frames = 0;
  // 0 = no time series; else LoopTestStats carries at most this many
  // (time, error) points of the frames evaluated, an even subset in time
  // order, for the paper's contact error over time figure (>= 0).
  int series_max_points = 0;

  // OK, or INVALID_ARGUMENT naming the field, its value and the rule.
  absl::Status Validate() const;
};

struct LoopTestStats {
  std::string thumb, finger;  // fingertip names (session.loop_fingertips)
  int64_t frames = 0;         // frames evaluated
  // Contact error |distance between tip centres - (r_thumb + r_finger)|,
  // metres, over the frames evaluated (p95: nearest rank).
  double mean_m = 0, median_m = 0, p95_m = 0, max_m = 0;
  // The error over time (LoopTestOptions::series_max_points of the frames,
  // mocap clock, metres); the same frames for any calibration of the same
  // session and options.
  std::vector<double> series_time_s;
  std::vector<double> series_error_m;
};

// Runs the loop test of `loop` with `calibration` (one per sensor, spec.sensors
// order) on the hand `kin` describes. Errors: INVALID_ARGUMENT for invalid
// options or session data, a session that is not LOOP_CLOSURE, unknown,
// identical or missing fingertip names, or calibration.size() != number of
// sensors; FAILED_PRECONDITION naming the joint when a joint moving either
// fingertip has no sensor stream in the session, or when no mocap frame lies
// within the sensor stream's span.
absl::StatusOr<LoopTestStats> RunLoopTest(const HandKinematics& kin, const SessionData& loop,
                                          const std::vector<JointCalibration>& calibration,
                                          const LoopTestOptions& options = {});

// The sensor data of one loop session at its mocap frames, as RunLoopTest and
// the loop-closure fit (loop_closure_fit.h) read it.
struct LoopFrames {
  int thumb = -1;   // spec.fingertips index
  int finger = -1;  // spec.fingertips index
  // The sensor joints (spec.sensors indices, increasing) moving either tip:
  // the only ones read.
  std::vector<int> joints;
  // Mocap frames used (in span, strided), increasing.
  std::vector<int64_t> frames;
  // Resampled raw counts, [frame][joints.size()].
  std::vector<double> raw;

  double Raw(size_t frame, size_t joint_slot) const {
    return raw[frame * joints.size() + joint_slot];
  }
};

// Validates `loop` and resamples the joints moving its two fingertips at its
// mocap frames (max_frames as in LoopTestOptions). Errors as RunLoopTest's,
// except for the calibration's.
absl::StatusOr<LoopFrames> ResampleLoopFrames(const HandKinematics& kin, const SessionData& loop,
                                              double clock_offset_s, int max_frames);

// The two fingertips of a loop session posed frame by frame under a
// calibration (FK on the composed model): the joints `frames` reads come
// from their raw values, every other joint stays at qpos0, which cannot
// change the tips' distance. Both the loop test and loop_consistency.h pose
// the tips this way.
class LoopTipPoser {
 public:
  // `kin` and `frames` must outlive the poser.
  static absl::StatusOr<LoopTipPoser> Create(const HandKinematics& kin, const LoopFrames& frames);

  // Poses frame f (index into frames.frames) with `calibration` (spec.sensors order).
  void Pose(size_t f, const std::vector<JointCalibration>& calibration);
  // After Pose: the tip centres (model frame, metres) and the FK data.
  Eigen::Map<const Eigen::Vector3d> thumb() const;
  Eigen::Map<const Eigen::Vector3d> finger() const;
  const mjData& data() const { return *data_; }
  // r_thumb + r_finger, metres: the centres' distance at contact.
  double contact_m() const { return contact_m_; }

 private:
  LoopTipPoser(const HandKinematics& kin, const LoopFrames& frames, MjDataPtr data);
  const HandKinematics* kin_;
  const LoopFrames* frames_;
  MjDataPtr data_;
  Eigen::VectorXd q_;
  double contact_m_ = 0;
  int thumb_site_ = -1, finger_site_ = -1;
};

}  // namespace calib::pipeline

#endif  // CALIB_CALIB_PIPELINE_LOOP_LOOP_TEST_H_
