#include "calib/pipeline/bundle_frame_step.h"

#include <Eigen/Cholesky>
#include <algorithm>

namespace calib::pipeline::internal {

void DampedFrameSystem(const FrameBlocks& b, double lambda, Eigen::MatrixXd* a,
                       Eigen::MatrixXd* hqg, Eigen::VectorXd* gq) {
  *a = b.hqq;
  *hqg = b.hqg;
  *gq = b.gq;
  const double max_diag = std::max(a->diagonal().maxCoeff(), 1e-300);
  for (int k = 0; k < a->rows(); ++k) {
    if (b.held[k]) {
      a->row(k).setZero(), a->col(k).setZero(), hqg->row(k).setZero(), (*gq)[k] = 0;
      (*a)(k, k) = 1;
    } else {
      (*a)(k, k) += lambda * (*a)(k, k) + 1e-12 * max_diag + kAngleDamping;
    }
  }
}

Eigen::VectorXd BoundedFrameStep(const FrameBlocks& b, double lambda, const Eigen::VectorXd& x,
                                 const Eigen::VectorXd& q, const std::vector<double>& lower,
                                 const std::vector<double>& upper) {
  const int n = static_cast<int>(q.size());
  Eigen::MatrixXd a, hqg;
  Eigen::VectorXd gq;
  DampedFrameSystem(b, lambda, &a, &hqg, &gq);
  const Eigen::VectorXd rhs = -(gq + hqg * x);
  std::vector<uint8_t> fixed(n, 0);
  Eigen::VectorXd dq_fixed = Eigen::VectorXd::Zero(n);
  Eigen::VectorXd out = q;
  for (int round = 0; round <= n; ++round) {
    Eigen::MatrixXd m = a;
    Eigen::VectorXd r = rhs;
    for (int k = 0; k < n; ++k) {
      if (!fixed[k]) continue;
      r -= m.col(k) * dq_fixed[k];
      m.row(k).setZero(), m.col(k).setZero();
      m(k, k) = 1;
      r[k] = dq_fixed[k];
    }
    out = q + m.ldlt().solve(r);
    bool crossed = false;
    for (int k = 0; k < n; ++k) {
      if (fixed[k] || (out[k] >= lower[k] && out[k] <= upper[k])) continue;
      fixed[k] = 1;
      dq_fixed[k] = (out[k] < lower[k] ? lower[k] : upper[k]) - q[k];
      crossed = true;
    }
    if (!crossed) break;
  }
  for (int k = 0; k < n; ++k) out[k] = std::min(std::max(out[k], lower[k]), upper[k]);
  return out;
}

}  // namespace calib::pipeline::internal
