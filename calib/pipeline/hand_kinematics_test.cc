#include "calib/pipeline/hand_kinematics.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <random>

#include "calib/testing/builtin_hand.h"

namespace calib::pipeline {
namespace {

// The analytic point Jacobian matches central differences of MuJoCo's FK at
// random poses, for every marker and every joint that moves it, and is
// exactly zero for the joints that do not.
TEST(HandKinematics, JacobianMatchesFiniteDifferences) {
  const ComposedModel& hand = testing::BuiltinHand();
  auto kin = HandKinematics::Create(hand);
  ASSERT_TRUE(kin.ok()) << kin.status();
  auto data = hand.model.MakeData();
  ASSERT_TRUE(data.ok());
  std::mt19937_64 rng(5);
  const std::vector<Eigen::Vector3d> sites = hand.MeasuredMarkerPositions();
  double worst = 0;
  for (int trial = 0; trial < 5; ++trial) {
    Eigen::VectorXd q(kin->num_joints());
    for (int k = 0; k < q.size(); ++k) {
      q[k] = std::uniform_real_distribution<double>(kin->lower(k), kin->upper(k))(rng);
    }
    for (int m = 0; m < kin->num_markers(); ++m) {
      hand.SetPose(q, data->get());
      const Eigen::Vector3d x = HandKinematics::Point(**data, kin->marker_body(m), sites[m]);
      const std::vector<int>& moving = kin->marker_joints(m);
      for (int k = 0; k < kin->num_joints(); ++k) {
        hand.SetPose(q, data->get());
        const Eigen::Vector3d analytic = kin->JacobianColumn(**data, k, x);
        constexpr double h = 1e-6;
        Eigen::VectorXd qp = q, qm = q;
        qp[k] += h, qm[k] -= h;
        hand.SetPose(qp, data->get());
        const Eigen::Vector3d xp = HandKinematics::Point(**data, kin->marker_body(m), sites[m]);
        hand.SetPose(qm, data->get());
        const Eigen::Vector3d xm = HandKinematics::Point(**data, kin->marker_body(m), sites[m]);
        const Eigen::Vector3d numeric = (xp - xm) / (2 * h);
        const bool moves = std::find(moving.begin(), moving.end(), k) != moving.end();
        if (moves) {
          worst = std::max(worst, (analytic - numeric).norm());
          EXPECT_NEAR((analytic - numeric).norm(), 0, 1e-7) << "marker " << m << " joint " << k;
        } else {
          EXPECT_NEAR(numeric.norm(), 0, 1e-9) << "marker " << m << " joint " << k;
        }
      }
    }
  }
  std::printf("worst |analytic - numeric| = %.3g m/rad\n", worst);
}

// Each finger's extension marker is moved by its own four joints and the two
// wrist joints, and the forearm markers by none.
TEST(HandKinematics, MarkerJointsFollowTheTree) {
  const ComposedModel& hand = testing::BuiltinHand();
  auto kin = HandKinematics::Create(hand);
  ASSERT_TRUE(kin.ok());
  const int ff_ext = hand.spec.MarkerIndex("ff_ext");
  const int forearm = hand.spec.MarkerIndex("forearm_1");
  std::vector<std::string> names;
  for (int k : kin->marker_joints(ff_ext)) names.push_back(kin->joint_name(k));
  EXPECT_EQ(names, (std::vector<std::string>{"WRJ2", "WRJ1", "FFJ4", "FFJ3", "FFJ2", "FFJ1"}));
  EXPECT_TRUE(kin->marker_joints(forearm).empty());
}

}  // namespace
}  // namespace calib::pipeline
