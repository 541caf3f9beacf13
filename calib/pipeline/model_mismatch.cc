#include "calib/pipeline/model_mismatch.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"

namespace calib::pipeline {
namespace {

// "ffdistal +60% (+-5%), mfdistal +87% (+-5%)", worst first.
std::string InconsistentBodies(const ModelConsistency& c) {
  std::vector<const BodyConsistency*> bad;
  for (const BodyConsistency& b : c.bodies) {
    if (b.mismatch) bad.push_back(&b);
  }
  std::sort(bad.begin(), bad.end(),
            [](const BodyConsistency* a, const BodyConsistency* b) { return a->excess > b->excess; });
  std::vector<std::string> parts;
  for (const BodyConsistency* b : bad) {
    parts.push_back(absl::StrFormat("%s %+.0f%% (+-%.0f%%)", b->name, 100 * b->excess,
                                    100 * b->excess_sigma));
  }
  return absl::StrJoin(parts, ", ");
}

// The largest kept corrections relative to their tolerance, up to `count`.
std::string LargestCorrections(const KinematicEstimate& k, const ComposedModel& nominal,
                               size_t count) {
  std::vector<size_t> order(k.params.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::sort(order.begin(), order.end(), [&](size_t a, size_t b) {
    return std::abs(k.values[a]) / k.params[a].prior_sigma >
           std::abs(k.values[b]) / k.params[b].prior_sigma;
  });
  std::vector<std::string> parts;
  for (size_t i = 0; i < std::min(count, order.size()); ++i) {
    const KinematicParameter& p = k.params[order[i]];
    const double v = k.values[order[i]];
    const double s = k.analysis.posterior_sigma[order[i]];
    parts.push_back(p.kind == KinematicParameterKind::kAxisTilt
                        ? absl::StrFormat("%s %+.2f deg (+-%.2f)", KinematicParameterName(nominal, p),
                                          v * 180 / M_PI, s * 180 / M_PI)
                        : absl::StrFormat("%s %+.2f mm (+-%.2f)", KinematicParameterName(nominal, p),
                                          1e3 * v, 1e3 * s));
  }
  return absl::StrJoin(parts, ", ");
}

}  // namespace

std::optional<std::string> ModelMismatchWarning(const TrackingResult& tracked,
                                                const ComposedModel& nominal,
                                                const SitePriors& priors,
                                                KinematicIdentification mode) {
  if (!tracked.consistency.mismatch) return std::nullopt;
  std::string out = absl::StrCat(
      "model_mismatch: the markers do not fit the nominal model (MJCF); residuals above the "
      "noise level of the forearm markers (chi-square per degree of freedom, 1-sigma band): ",
      InconsistentBodies(tracked.consistency));
  std::vector<std::string> moved;
  for (size_t m = 0; m < nominal.spec.markers.size(); ++m) {
    if (nominal.spec.markers[m].extension.empty()) continue;
    const double shift_sigmas =
        (tracked.state.sites[m] - priors.measured[m]).norm() / priors.sigma_m[m];
    if (shift_sigmas > kExtensionShiftSigmas) {
      moved.push_back(absl::StrFormat("%s %.1f sigma", nominal.spec.markers[m].id, shift_sigmas));
    }
  }
  if (!moved.empty()) {
    absl::StrAppend(&out, "; extension tips moved beyond their stated precision: ",
                    absl::StrJoin(moved, ", "));
  }
  if (!tracked.kinematics.has_value()) {
    absl::StrAppend(
        &out, mode == KinematicIdentification::kOff
                  ? ". Kinematic identification is off (tracking.identification): turn it on, or "
                    "re-measure these links; the curves of the joints that move them may be off "
                    "by up to a few degrees"
                  : ". Kinematic identification did not run");
    return out;
  }
  const KinematicEstimate& k = *tracked.kinematics;
  absl::StrAppendFormat(&out,
                        ". Kinematic identification kept %d of %d combinations of axis tilts "
                        "and link positions; largest: %s",
                        k.analysis.identified_rank, static_cast<int>(k.params.size()),
                        LargestCorrections(k, nominal, 3));
  if (tracked.corrected_consistency.has_value() && tracked.corrected_consistency->mismatch) {
    absl::StrAppend(&out,
                    ". The corrected model still does not fit (",
                    InconsistentBodies(*tracked.corrected_consistency),
                    "): the error is larger or of another kind than the model tolerance allows; "
                    "re-measure these links or widen the tolerance");
  } else {
    absl::StrAppend(&out,
                    ". The corrected model fits and every later stage used it; export it "
                    "(format MJCF) for your simulator and planners, and check these links against "
                    "their drawings");
  }
  return out;
}

}  // namespace calib::pipeline
