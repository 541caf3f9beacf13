#include "calib/pipeline/kinematic_identifiability.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <cmath>
#include <limits>

#include "absl/strings/str_format.h"
#include "calib/check.h"

namespace calib::pipeline {

absl::Status IdentifiabilityOptions::Validate() const {
  if (!(min_information_ratio > 0)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("min_information_ratio = %g: must be > 0", min_information_ratio));
  }
  return absl::OkStatus();
}

Eigen::VectorXd KinematicIdentifiability::ProjectOntoIdentified(
    const Eigen::VectorXd& values, const KinematicParameters& params) const {
  CALIB_CHECK(values.size() == static_cast<Eigen::Index>(params.size()));
  CALIB_CHECK(directions.cols() == values.size());
  Eigen::VectorXd sigma(values.size());
  for (size_t i = 0; i < params.size(); ++i) sigma[i] = params[i].prior_sigma;
  const Eigen::Index p = values.size();
  const auto kept = directions.rightCols(identified_rank);  // ascending order
  const Eigen::VectorXd z = values.cwiseQuotient(sigma);
  return (kept * (kept.transpose() * z)).cwiseProduct(sigma).head(p);
}

absl::StatusOr<KinematicIdentifiability> AnalyseIdentifiability(
    const Eigen::MatrixXd& information, const KinematicParameters& params,
    const IdentifiabilityOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  const Eigen::Index p = static_cast<Eigen::Index>(params.size());
  const Eigen::Index first = information.rows() - p;
  if (information.rows() != information.cols() || first < 0 || p == 0) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "identifiability: information is %dx%d for %d parameters", information.rows(),
        information.cols(), p));
  }
  Eigen::VectorXd sigma(p);
  for (Eigen::Index i = 0; i < p; ++i) sigma[i] = params[i].prior_sigma;
  // The kinematic block with the transform and sites marginalised out.
  Eigen::MatrixXd marginal = information.bottomRightCorner(p, p);
  if (first > 0) {
    Eigen::LLT<Eigen::MatrixXd> shared(information.topLeftCorner(first, first));
    if (shared.info() != Eigen::Success) {
      return absl::FailedPreconditionError(
          "identifiability: the transform and sites are not determined (their information is "
          "not positive definite)");
    }
    const Eigen::MatrixXd cross = information.topRightCorner(first, p);
    marginal -= cross.transpose() * shared.solve(cross);
  }
  KinematicIdentifiability out;
  const Eigen::MatrixXd covariance = marginal.ldlt().solve(Eigen::MatrixXd::Identity(p, p));
  out.posterior_sigma = covariance.diagonal().cwiseMax(0).cwiseSqrt();
  // The data's information alone, in units of the prior: identity is what
  // the prior says about every parameter.
  Eigen::MatrixXd scaled = sigma.asDiagonal() * marginal * sigma.asDiagonal();
  scaled -= Eigen::MatrixXd::Identity(p, p);
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eigen(0.5 * (scaled + scaled.transpose()));
  out.directions = eigen.eigenvectors();
  out.information_ratio = eigen.eigenvalues().cwiseMax(0);
  // A ratio at round-off level counts as this small: the parameters its
  // direction touches only by round-off keep a finite data sigma.
  constexpr double kRatioFloor = 1e-8;
  out.data_sigma.resize(p);
  out.identified.assign(p, 0);
  for (Eigen::Index i = 0; i < p; ++i) {
    double inverse = 0;  // (scaled data information)^-1, entry (i, i)
    for (Eigen::Index j = 0; j < p; ++j) {
      inverse += out.directions(i, j) * out.directions(i, j) /
                 std::max(out.information_ratio[j], kRatioFloor);
    }
    out.data_sigma[i] = inverse < 1e8 ? sigma[i] * std::sqrt(inverse)
                                       : std::numeric_limits<double>::infinity();
    out.identified[i] = inverse <= 1.0 / options.min_information_ratio;
  }
  for (Eigen::Index j = 0; j < p; ++j) {
    out.identified_rank += out.information_ratio[j] >= options.min_information_ratio;
  }
  return out;
}

}  // namespace calib::pipeline
