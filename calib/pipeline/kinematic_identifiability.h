// Which kinematic corrections the sessions determine: the identifiability
// analysis kinematic-calibration toolkits run to find the base parameters.
//
// Input: the information matrix of the alignment's shared unknowns at the
// solution (BundleSummary::information: transform, sites, then the
// kinematic parameters), priors included. The sites and the transform are
// marginalised out (they are estimated too, and a correction they can
// imitate is not determined by the markers), the priors' own information
// is removed, and what remains, scaled by the prior sigmas, is
// eigen-decomposed: an eigenvalue is how many times more the data says about
// that combination of corrections than the model tolerance does. Combinations
// at or above min_information_ratio are identified; the others are not
// determined by these sessions and stay nominal (ProjectOntoIdentified). An
// axis shift along its own axis, for example, moves no marker: its
// eigenvalue is 0.
//
// Example:
//   absl::StatusOr<KinematicIdentifiability> id =
//       AnalyseIdentifiability(summary.information, params, {});
//   values = id->ProjectOntoIdentified(values, params);
#ifndef CALIB_CALIB_PIPELINE_KINEMATIC_IDENTIFIABILITY_H_
#define CALIB_CALIB_PIPELINE_KINEMATIC_IDENTIFIABILITY_H_

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "calib/pipeline/kinematic_corrections.h"

namespace calib::pipeline {

struct IdentifiabilityOptions {
  // A combination of corrections is identified when the data's information
  // on it is at least this many times the prior's (> 0). 3: its data-only
  // 1-sigma is at most 0.58 of the model tolerance. On engine_bench
  // --model-error seeds 7, 11, 12 the mean joint error was 0.38 / 0.33 /
  // 0.32 deg at 3, 0.41 / 0.39 / 0.33 at 9, and 0.38 on seed 7 with no
  // projection at all (the plain MAP estimate; worst joint 1.44 against
  // 1.09 at 3).
  double min_information_ratio = 3.0;
  // OK, or INVALID_ARGUMENT naming the field, its value and the rule.
  absl::Status Validate() const;
};

struct KinematicIdentifiability {
  // Per parameter: 1-sigma of its estimate (priors included), and of the
  // data alone (inf when the data say nothing about it on its own).
  Eigen::VectorXd posterior_sigma;
  Eigen::VectorXd data_sigma;
  // Per parameter: 1 when its data-only information reaches
  // min_information_ratio times its prior's, i.e. it is determined on its
  // own, not only in combination.
  std::vector<uint8_t> identified;
  // Eigen-decomposition of the prior-scaled data information, ascending:
  // directions (columns, in units of each parameter's prior sigma) and
  // their information ratios.
  Eigen::MatrixXd directions;
  Eigen::VectorXd information_ratio;
  int identified_rank = 0;  // ratios at or above the threshold

  // `values` with the combinations below the threshold set to nominal
  // (zero): z = values / sigma_prior projected onto the identified
  // directions.
  Eigen::VectorXd ProjectOntoIdentified(const Eigen::VectorXd& values,
                                        const KinematicParameters& params) const;
};

// `information` is (first + params.size()) square with the kinematic
// parameters last, `first` = 6 + 3 x markers. Errors: INVALID_ARGUMENT for
// bad options or sizes; FAILED_PRECONDITION when the transform and sites'
// block is not positive definite (they are undetermined).
absl::StatusOr<KinematicIdentifiability> AnalyseIdentifiability(
    const Eigen::MatrixXd& information, const KinematicParameters& params,
    const IdentifiabilityOptions& options);

}  // namespace calib::pipeline

#endif  // CALIB_CALIB_PIPELINE_KINEMATIC_IDENTIFIABILITY_H_
