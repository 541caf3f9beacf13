// The model_mismatch warning: what the consistency diagnostics
// (model_consistency.h) and kinematic identification found, said to the
// user in one line with the bodies, the sizes and what to do.
//
// Example:
//   if (std::optional<std::string> w = ModelMismatchWarning(tracked, spec, priors, options))
//     result.warnings.push_back(*w);
#ifndef CALIB_CALIB_PIPELINE_MODEL_MISMATCH_H_
#define CALIB_CALIB_PIPELINE_MODEL_MISMATCH_H_

#include <optional>
#include <string>

#include "calib/pipeline/bundle_adjust.h"
#include "calib/pipeline/tracking_solve.h"
#include "calib/robot_spec.h"

namespace calib::pipeline {

// Extension-tip sites that moved this many of their stated sigmas (3D
// distance over the per-axis sigma) are named as further evidence.
inline constexpr double kExtensionShiftSigmas = 3.0;

// Empty when the nominal model fits (tracked.consistency.mismatch false).
// Otherwise "model_mismatch: ..." naming the inconsistent bodies with their
// excess, extension tips that moved beyond kExtensionShiftSigmas, and then
// either the identification's outcome (combinations kept, the largest
// corrections, whether the corrected model fits) or, when identification
// was off, the advice to turn it on or re-measure.
std::optional<std::string> ModelMismatchWarning(const TrackingResult& tracked,
                                                const ComposedModel& nominal,
                                                const SitePriors& priors,
                                                KinematicIdentification mode);

}  // namespace calib::pipeline

#endif  // CALIB_CALIB_PIPELINE_MODEL_MISMATCH_H_
