#include "calib/pipeline/bundle_adjust.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <random>

#include "calib/pipeline/kinematic_corrections.h"
#include "calib/pipeline/kinematic_identifiability.h"
#include "calib/check.h"
#include "calib/testing/builtin_hand.h"

namespace calib::pipeline {
namespace {

constexpr double kNoiseM = 0.0005;

// Frames of the built-in hand at random poses, every marker seen, with the
// markers predicted by `truth` (the hand corrected by known values) plus
// noise, the sites at their measured positions and the transform identity;
// the starting angles are the true ones plus 2 deg of noise.
AlignmentFrames SyntheticFrames(const ComposedModel& hand, const HandKinematics& kin,
                                const ComposedModel& truth, int count, uint64_t seed,
                                std::vector<Eigen::VectorXd>* true_angles) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> gauss(0, 1);
  auto data = truth.model.MakeData();
  CALIB_CHECK(data.ok());
  const std::vector<Eigen::Vector3d> sites = hand.MeasuredMarkerPositions();
  AlignmentFrames frames;
  for (int f = 0; f < count; ++f) {
    Eigen::VectorXd q(kin.num_joints());
    for (int k = 0; k < q.size(); ++k) {
      q[k] = std::uniform_real_distribution<double>(kin.lower(k), kin.upper(k))(rng);
    }
    Eigen::Matrix3Xd x;
    truth.MarkerPositions(q, sites, data->get(), &x);
    for (Eigen::Index m = 0; m < x.cols(); ++m) {
      x.col(m) += kNoiseM * Eigen::Vector3d(gauss(rng), gauss(rng), gauss(rng));
    }
    frames.mocap_m.push_back(x);
    frames.visible.emplace_back(x.cols(), 1);
    Eigen::VectorXd start = q;
    for (int k = 0; k < q.size(); ++k) start[k] += 0.035 * gauss(rng);
    frames.angles_rad.push_back(start);
    true_angles->push_back(q);
  }
  return frames;
}

// The joint solve with kinematic parameters recovers a known perturbation
// of every axis and body (0.5 deg tilts, 0.3 mm body shifts per component)
// from 400 frames: each estimate within 4 posterior sigmas; and the analysis
// flags a deliberately unobservable parameter.
TEST(SolveBundle, IdentifiesAKnownAxisPerturbation) {
  const ComposedModel& hand = testing::BuiltinHand();
  auto kin = HandKinematics::Create(hand);
  ASSERT_TRUE(kin.ok());
  KinematicParameters params = DefaultKinematicParameters(hand, {});
  // A deliberately unobservable parameter: FFJ1's anchor moved along its
  // own axis moves nothing.
  const int ffj1 = 5;
  ASSERT_EQ(hand.spec.sensors[ffj1].joint, "FFJ1");
  const int along = static_cast<int>(params.size());
  params.push_back({ffj1, KinematicParameterKind::kAxisShift,
                    Eigen::Map<const Eigen::Vector3d>(hand.model.mj().jnt_axis +
                                                      3 * hand.sensor_joint_ids[ffj1]),
                    0.0005, 3});
  std::mt19937_64 rng(11);
  std::normal_distribution<double> gauss(0, 1);
  Eigen::VectorXd truth_values(params.size());
  for (size_t i = 0; i < params.size(); ++i) {
    truth_values[i] = (params[i].kind == KinematicParameterKind::kAxisTilt ? 0.5 * M_PI / 180
                                                                           : 0.0003) *
                      gauss(rng);
  }
  absl::StatusOr<ComposedModel> truth = CorrectedModel(hand, params, truth_values);
  ASSERT_TRUE(truth.ok());
  std::vector<Eigen::VectorXd> true_angles;
  AlignmentFrames frames = SyntheticFrames(hand, *kin, *truth, 400, 5, &true_angles);
  SitePriors priors;
  priors.measured = hand.MeasuredMarkerPositions();
  for (const MarkerSpec& m : hand.spec.markers) {
    priors.sigma_m.push_back(m.extension.empty() ? 0.0025 : 0.0002);
  }
  SiteTransformState state;
  state.sites = priors.measured;
  BundleOptions options;
  options.marker_noise_m = kNoiseM;
  absl::StatusOr<BundleSummary> summary =
      SolveBundle(*kin, priors, options, &frames, &state, nullptr, &params);
  ASSERT_TRUE(summary.ok()) << summary.status();
  ASSERT_EQ(state.kinematic_values.size(), static_cast<Eigen::Index>(params.size()));
  absl::StatusOr<KinematicIdentifiability> id =
      AnalyseIdentifiability(summary->information, params, {});
  ASSERT_TRUE(id.ok()) << id.status();
  // Every estimate within 4 posterior sigmas of the truth (the MAP with the
  // right prior), and overall much closer than nominal (zero) is.
  double error_ss = 0, truth_ss = 0;
  for (size_t i = 0; i + 1 < params.size(); ++i) {
    const double scale = params[i].prior_sigma;
    const double error = state.kinematic_values[i] - truth_values[i];
    if (std::getenv("CALIB_TEST_VERBOSE") != nullptr) {
      std::printf("%-22s true %9.3g est %9.3g post %9.3g data %9.3g\n",
                  KinematicParameterName(hand, params[i]).c_str(), truth_values[i],
                  state.kinematic_values[i], id->posterior_sigma[i], id->data_sigma[i]);
    }
    EXPECT_LT(std::abs(error), 4 * id->posterior_sigma[i]) << KinematicParameterName(hand, params[i]);
    error_ss += std::pow(error / scale, 2);
    truth_ss += std::pow(truth_values[i] / scale, 2);
  }
  EXPECT_LT(error_ss, 0.64 * truth_ss);
  // 400 frames determine about half of the combinations.
  EXPECT_GE(id->identified_rank, 30);
  std::printf("rank %d of %zu; error / truth (prior units, rms) %.3f\n", id->identified_rank,
              params.size(), std::sqrt(error_ss / truth_ss));
  // The shift along the axis: not identified, the data say nothing about it
  // (its direction has information ratio 0), and it stays at its prior.
  EXPECT_FALSE(id->identified[along]);
  EXPECT_GT(id->data_sigma[along], 20 * 0.0005);
  EXPECT_NEAR(id->posterior_sigma[along], 0.0005, 1e-7);
  EXPECT_NEAR(id->information_ratio[0], 0, 1e-6);
  // It lies in the span of the unidentified directions (up to the ~1 deg
  // by which the estimated tilts turn the real axis away from it).
  EXPECT_LT(id->directions.row(along).tail(id->identified_rank).norm(), 5e-3);
  EXPECT_LT(std::abs(state.kinematic_values[along] - truth_values[along]), 3 * 0.0005);
  // Projection onto the identified combinations zeroes it.
  const Eigen::VectorXd projected = id->ProjectOntoIdentified(state.kinematic_values, params);
  EXPECT_NEAR(projected[along], 0, 5e-6);  // 1% of its prior sigma
}

}  // namespace
}  // namespace calib::pipeline
