// Does the nominal model fit the markers? The consistency diagnostics
// behind the model_mismatch warning.
//
// With the model right and the mocap noise as stated, each marker's squared
// residuals after the joint solve, in noise units, are chi-square with the
// degrees of freedom the fit leaves them (BundleSummary::marker_chi2,
// marker_dof): chi2 / dof = 1 +- sqrt(2 / dof). Per-frame angles and sites
// absorb most of a model error (on the issue-13 hand, mispredictions of
// 1.1 mm rms against 0.5 mm of noise raised the residual rms by only 5%),
// but over thousands of samples what is left is far outside that band.
//
// Noise is never known exactly, and a stated 0.5 mm that is really 0.55 mm
// raises every ratio by 21%. So the ratios are compared with those of the
// markers on bodies no sensor joint moves (the forearm's, whose sites are
// free: only noise is left in them) when they have the degrees of freedom
// to say (min_reference_dof), and with 1 otherwise. A body whose ratio
// exceeds the reference by more than min_excess and by significance_sigmas
// of its spread is inconsistent with the model.
//
// Example:
//   ModelConsistency c = AssessMarkerConsistency(kin, summary.marker_chi2,
//                                                summary.marker_dof, {});
//   if (c.mismatch) for (const BodyConsistency& b : c.bodies) if (b.mismatch) ...
#ifndef CALIB_CALIB_PIPELINE_MODEL_CONSISTENCY_H_
#define CALIB_CALIB_PIPELINE_MODEL_CONSISTENCY_H_

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "calib/pipeline/hand_kinematics.h"

namespace calib::pipeline {

struct ConsistencyOptions {
  // Relative excess of chi2 / dof over the reference below which a body
  // counts as consistent however significant (>= 0): 0.1, i.e. residuals
  // 5% above the noise, the size the issue-13 model error produced.
  double min_excess = 0.1;
  // And the excess must be this many of its standard deviations (> 0).
  double significance_sigmas = 5.0;
  // Degrees of freedom the reference markers need to set the noise level
  // (>= 1); with fewer the stated noise is the reference.
  double min_reference_dof = 300;
  // OK, or INVALID_ARGUMENT naming the field, its value and the rule.
  absl::Status Validate() const;
};

struct BodyConsistency {
  int body = 0;              // MuJoCo body id
  std::string name;          // its name in the model
  std::vector<int> markers;  // spec indices of its markers
  double chi2 = 0, dof = 0;
  double ratio = 0;           // chi2 / dof
  double excess = 0;          // ratio / reference - 1
  double excess_sigma = 0;    // its standard deviation under the model
  bool reference = false;     // a body no sensor joint moves
  bool mismatch = false;
};

struct ModelConsistency {
  // chi2 / dof the ratios are compared with, and whether it came from the
  // reference markers (else the stated noise: 1).
  double reference_ratio = 1;
  bool reference_from_markers = false;
  std::vector<BodyConsistency> bodies;  // bodies with markers, by body id
  bool mismatch = false;                // any body
};

// Per-marker chi2 and dof in spec order (sizes must equal kin's markers).
ModelConsistency AssessMarkerConsistency(const HandKinematics& kin,
                                         const std::vector<double>& marker_chi2,
                                         const std::vector<double>& marker_dof,
                                         const ConsistencyOptions& options);

}  // namespace calib::pipeline

#endif  // CALIB_CALIB_PIPELINE_MODEL_CONSISTENCY_H_
