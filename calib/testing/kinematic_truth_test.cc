#include "calib/testing/kinematic_truth.h"

#include <gtest/gtest.h>

#include <random>

#include "calib/pipeline/hand_kinematics.h"
#include "calib/check.h"
#include "calib/testing/builtin_hand.h"

namespace calib::testing {
namespace {

// Worst spread, over random poses, of a true-hand marker seen in the
// corrected hand's body frame: what no site offset can absorb.
double WorstSpreadM(const ComposedModel& hand, const ComposedModel& true_hand,
                    const ComposedModel& corrected) {
  auto kin = pipeline::HandKinematics::Create(hand);
  CALIB_CHECK(kin.ok());
  auto d_true = true_hand.model.MakeData();
  auto d_corr = corrected.model.MakeData();
  CALIB_CHECK(d_true.ok() && d_corr.ok());
  std::mt19937_64 rng(1);
  const std::vector<Eigen::Vector3d> sites = hand.MeasuredMarkerPositions();
  std::vector<std::vector<Eigen::Vector3d>> in_body(sites.size());
  for (int trial = 0; trial < 30; ++trial) {
    Eigen::VectorXd q(kin->num_joints());
    for (int k = 0; k < q.size(); ++k) {
      q[k] = std::uniform_real_distribution<double>(kin->lower(k), kin->upper(k))(rng);
    }
    Eigen::Matrix3Xd x_true;
    true_hand.MarkerPositions(q, sites, d_true->get(), &x_true);
    corrected.SetPose(q, d_corr->get());
    for (size_t m = 0; m < sites.size(); ++m) {
      const int b = kin->marker_body(static_cast<int>(m));
      const Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> r((*d_corr)->xmat + 9 * b);
      const Eigen::Map<const Eigen::Vector3d> p((*d_corr)->xpos + 3 * b);
      in_body[m].push_back(r.transpose() * (x_true.col(static_cast<Eigen::Index>(m)) - p));
    }
  }
  double worst = 0;
  for (const auto& v : in_body) {
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (const auto& x : v) mean += x / static_cast<double>(v.size());
    for (const auto& x : v) worst = std::max(worst, (x - mean).norm());
  }
  return worst;
}

// The nominal hand corrected by the equivalent values moves every marker as
// the true hand does, up to a constant offset in the marker's body frame
// (what the sites absorb), at the reference sizes: with the default
// parameters (tilts, body shifts) and with tilts and anchor shifts (which
// need anchor errors too, and accumulate the body offsets).
TEST(TrueKinematicValues, ReproduceTheTrueHandUpToSiteOffsets) {
  const ComposedModel& hand = BuiltinHand();
  for (const bool anchors : {false, true}) {
    SCOPED_TRACE(anchors ? "tilts and anchor shifts" : "default parameters");
    sim::ModelErrorOptions options = sim::ModelErrorOptions::Reference();
    if (anchors) options.joint_position_sigma_m = 0.0003;
    sim::ModelErrorTruth truth;
    absl::StatusOr<ComposedModel> true_hand = sim::TrueHand(hand, options, 7, &truth);
    ASSERT_TRUE(true_hand.ok()) << true_hand.status();
    pipeline::KinematicParameters params = pipeline::DefaultKinematicParameters(hand, {});
    if (anchors) {
      pipeline::KinematicParameters with_anchors;
      for (const pipeline::KinematicParameter& p : params) {
        if (p.kind == pipeline::KinematicParameterKind::kAxisTilt) with_anchors.push_back(p);
        if (p.kind != pipeline::KinematicParameterKind::kAxisTilt || p.component != 2) continue;
        // The anchor shifts along the tilts' directions (both perpendicular).
        const pipeline::KinematicParameter& first = with_anchors[with_anchors.size() - 2];
        with_anchors.push_back({p.joint, pipeline::KinematicParameterKind::kAxisShift,
                                first.direction, 0.0005, 1});
        with_anchors.push_back({p.joint, pipeline::KinematicParameterKind::kAxisShift,
                                p.direction, 0.0005, 2});
      }
      params = with_anchors;
    }
    absl::StatusOr<ComposedModel> corrected =
        pipeline::CorrectedModel(hand, params, TrueKinematicValues(hand, params, truth));
    ASSERT_TRUE(corrected.ok());
    const double nominal_m = WorstSpreadM(hand, *true_hand, hand);
    const double corrected_m = WorstSpreadM(hand, *true_hand, *corrected);
    std::printf("%s: worst spread of a true marker in its body frame: nominal %.4f mm, "
                "corrected %.4f mm\n",
                anchors ? "tilts + anchor shifts" : "default", 1e3 * nominal_m, 1e3 * corrected_m);
    EXPECT_GT(nominal_m, 0.001);
    EXPECT_LT(corrected_m, 0.05 * nominal_m);
  }
}

}  // namespace
}  // namespace calib::testing
