// The per-frame pieces of the joint solve (bundle_adjust.cc): a frame's
// normal-equation blocks, its damped angle system and its bound-aware angle
// step. Internal to bundle_adjust.cc; here so that file stays one
// responsibility (the solve) and these can be read on their own.
#ifndef CALIB_CALIB_PIPELINE_BUNDLE_FRAME_STEP_H_
#define CALIB_CALIB_PIPELINE_BUNDLE_FRAME_STEP_H_

#include <Eigen/Core>
#include <cstdint>
#include <vector>

namespace calib::pipeline::internal {

// One frame's normal-equation blocks (undamped) at the current point.
struct FrameBlocks {
  Eigen::MatrixXd hqq;        // n x n
  Eigen::MatrixXd hqg;        // n x G
  Eigen::VectorXd gq;         // n
  std::vector<uint8_t> held;  // joints held at a bound this step
};

// Absolute LM damping of every free angle (chi-square units per rad^2):
// negligible against a seen joint's curvature (~1e4), it bounds the step of
// a joint the frame's markers barely see, which otherwise took 2-7 rad
// steps on the reference session.
inline constexpr double kAngleDamping = 1.0;

// A frame's damped system for its angle step dq, A dq = -(gq + hqg x):
// joints held at a bound get an identity row (dq = 0), the others LM damping
// relative to their curvature plus kAngleDamping, which bounds the step of a
// joint the frame's markers barely see.
void DampedFrameSystem(const FrameBlocks& b, double lambda, Eigen::MatrixXd* a,
                       Eigen::MatrixXd* hqg, Eigen::VectorXd* gq);

// The frame's angles after the shared step x when its unconstrained step
// leaves the limits: joints that would cross are fixed on their bound and
// the others re-solved given them (the minimiser of the frame's damped model
// on that face), until no free joint crosses. Clamping the unconstrained
// step instead moves the frame off its model, and on the reference session
// most rejected steps were those with clamped joints.
Eigen::VectorXd BoundedFrameStep(const FrameBlocks& b, double lambda, const Eigen::VectorXd& x,
                                 const Eigen::VectorXd& q, const std::vector<double>& lower,
                                 const std::vector<double>& upper);

}  // namespace calib::pipeline::internal

#endif  // CALIB_CALIB_PIPELINE_BUNDLE_FRAME_STEP_H_
