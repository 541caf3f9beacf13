#include "calib/pipeline/model_consistency.h"

#include <cmath>
#include <map>

#include "absl/strings/str_format.h"
#include "calib/check.h"

namespace calib::pipeline {

absl::Status ConsistencyOptions::Validate() const {
  if (!(min_excess >= 0)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("min_excess = %g: must be >= 0", min_excess));
  }
  if (!(significance_sigmas > 0)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("significance_sigmas = %g: must be > 0", significance_sigmas));
  }
  if (!(min_reference_dof >= 1)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("min_reference_dof = %g: must be >= 1", min_reference_dof));
  }
  return absl::OkStatus();
}

ModelConsistency AssessMarkerConsistency(const HandKinematics& kin,
                                         const std::vector<double>& marker_chi2,
                                         const std::vector<double>& marker_dof,
                                         const ConsistencyOptions& options) {
  CALIB_CHECK(static_cast<int>(marker_chi2.size()) == kin.num_markers() &&
              marker_dof.size() == marker_chi2.size());
  std::map<int, BodyConsistency> by_body;
  for (int m = 0; m < kin.num_markers(); ++m) {
    BodyConsistency& b = by_body[kin.marker_body(m)];
    b.body = kin.marker_body(m);
    b.markers.push_back(m);
    b.chi2 += marker_chi2[m];
    b.dof += marker_dof[m];
    b.reference = kin.marker_joints(m).empty();
  }
  ModelConsistency out;
  double ref_chi2 = 0, ref_dof = 0;
  for (const auto& [body, b] : by_body) {
    if (b.reference) ref_chi2 += b.chi2, ref_dof += b.dof;
  }
  if (ref_dof >= options.min_reference_dof && ref_chi2 > 0) {
    out.reference_ratio = ref_chi2 / ref_dof;
    out.reference_from_markers = true;
  }
  const mjModel& model = kin.composed().model.mj();
  for (auto& [body, b] : by_body) {
    const char* name = mj_id2name(&model, mjOBJ_BODY, body);
    b.name = name != nullptr ? name : "";
    if (b.dof > 0) {
      b.ratio = b.chi2 / b.dof;
      b.excess = b.ratio / out.reference_ratio - 1;
      // Both ratios are noisy: sqrt(2 / dof) each, relative.
      b.excess_sigma = std::sqrt(2 / b.dof + (out.reference_from_markers ? 2 / ref_dof : 0));
      b.mismatch = !b.reference && b.excess > options.min_excess &&
                   b.excess > options.significance_sigmas * b.excess_sigma;
    }
    out.mismatch |= b.mismatch;
    out.bodies.push_back(std::move(b));
  }
  return out;
}

}  // namespace calib::pipeline
