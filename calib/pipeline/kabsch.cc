// Weighted Procrustes (bundle_adjust.h), the alignment's initial transform.
#include <Eigen/LU>
#include <Eigen/SVD>
#include <algorithm>

#include "absl/strings/str_format.h"
#include "calib/check.h"
#include "calib/pipeline/bundle_adjust.h"

namespace calib::pipeline {

absl::Status Kabsch(const Eigen::Matrix3Xd& a, const Eigen::Matrix3Xd& b, const Eigen::VectorXd& w,
                    Eigen::Matrix3d* rotation, Eigen::Vector3d* translation) {
  CALIB_CHECK(a.cols() == b.cols() && a.cols() == w.size()) << "Kabsch: size mismatch";
  const double total = w.sum();
  int used = 0;
  for (Eigen::Index i = 0; i < w.size(); ++i) used += w[i] > 0 ? 1 : 0;
  if (used < 3 || !(total > 0)) {
    return absl::FailedPreconditionError(
        absl::StrFormat("Procrustes needs 3 weighted point pairs, got %d", used));
  }
  const Eigen::Vector3d ca = (a * w) / total;
  const Eigen::Vector3d cb = (b * w) / total;
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (Eigen::Index i = 0; i < w.size(); ++i) {
    cov += w[i] * (b.col(i) - cb) * (a.col(i) - ca).transpose();
  }
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(cov, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Vector3d sv = svd.singularValues();
  if (!(sv[1] > 1e-12 * std::max(sv[0], 1e-300))) {
    return absl::FailedPreconditionError(
        "Procrustes: the markers are collinear, the rotation is undetermined");
  }
  Eigen::Matrix3d fix = Eigen::Matrix3d::Identity();
  if ((svd.matrixU() * svd.matrixV().transpose()).determinant() < 0) fix(2, 2) = -1;
  *rotation = svd.matrixU() * fix * svd.matrixV().transpose();
  *translation = cb - *rotation * ca;
  return absl::OkStatus();
}

}  // namespace calib::pipeline
