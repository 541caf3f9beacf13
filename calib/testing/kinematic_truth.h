// The simulator's model error (calib/sim/model_error.h) expressed in the
// engine's kinematic parameters (calib/pipeline/kinematic_corrections.h),
// for comparing identified corrections with truth in tests and benchmarks.
//
// Tilts: the true axis a in the nominal basis, t_i = (a . u_i) / (a . a0).
// Body shifts: the body's own offset (in its parent's frame).
// Axis shifts: a moving body's offset is, seen from the markers, a shift of the
// anchor of its joint and of everything the body carries (the sites absorb
// the last body's share), so the equivalent anchor shift of a joint is the
// sum of the offsets of its body and every moving body above it, each in
// the joint's frame at the zero pose, plus its own anchor error, projected
// on u_1, u_2 (first order in the errors).
#ifndef CALIB_CALIB_TESTING_KINEMATIC_TRUTH_H_
#define CALIB_CALIB_TESTING_KINEMATIC_TRUTH_H_

#include <Eigen/Core>

#include "calib/compose.h"
#include "calib/pipeline/kinematic_corrections.h"
#include "calib/sim/model_error.h"

namespace calib::testing {

// One value per parameter (params order), in the parameters' units.
Eigen::VectorXd TrueKinematicValues(const ComposedModel& nominal,
                                    const pipeline::KinematicParameters& params,
                                    const sim::ModelErrorTruth& truth);

}  // namespace calib::testing

#endif  // CALIB_CALIB_TESTING_KINEMATIC_TRUTH_H_
