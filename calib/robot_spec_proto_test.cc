#include "calib/robot_spec_proto.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>

namespace calib {
namespace {

std::string ModelsDir() {
  const char* env = std::getenv("CALIB_MODELS_DIR");
  return env ? env : "models";
}

TEST(RobotSpecProtoTest, BuiltinConfigConvertsAndRoundTrips) {
  absl::StatusOr<v1::RobotConfig> config =
      RobotConfigFromJsonFile(ModelsDir() + "/shadow_hand/robot.json");
  ASSERT_TRUE(config.ok()) << config.status();
  absl::StatusOr<RobotSpec> spec = RobotSpecFromProto(*config);
  ASSERT_TRUE(spec.ok()) << spec.status();
  EXPECT_EQ(spec->sensors.size(), 24u);
  EXPECT_EQ(spec->markers.size(), 25u);
  EXPECT_EQ(spec->extensions.size(), 5u);
  EXPECT_EQ(spec->fingertips.size(), 5u);

  // Extension-tip markers take the machined tip and its tight sigma.
  int on_extension = 0;
  for (const MarkerSpec& m : spec->markers) {
    if (m.extension.empty()) continue;
    ++on_extension;
    const ExtensionSpec& e = spec->extensions[spec->ExtensionIndex(m.extension)];
    EXPECT_EQ(m.body, e.body);
    EXPECT_EQ(m.position_m, e.tip_m);
    EXPECT_GT(m.position_sigma_m, 0);
    EXPECT_LE(m.position_sigma_m, 0.001);
  }
  EXPECT_EQ(on_extension, 5);
  // Back to the wire and again: stable (the extension markers' sigma is now
  // explicit, so the first conversion is not the identity).
  const v1::RobotConfig once = RobotSpecToProto(*spec);
  absl::StatusOr<RobotSpec> again = RobotSpecFromProto(once);
  ASSERT_TRUE(again.ok());
  EXPECT_TRUE(RobotSpecToProto(*again).SerializeAsString() == once.SerializeAsString());
  EXPECT_EQ(once.sensors_size(), config->sensors_size());
  EXPECT_EQ(once.markers(0).body(), config->markers(0).body());
}

TEST(RobotSpecProtoTest, ModelToleranceConvertsUnitsAndRoundTrips) {
  v1::RobotConfig config;
  EXPECT_EQ(RobotSpecFromProto(config)->model_tolerance.link_position_sigma_m, 0);  // default
  config.mutable_model_tolerance()->set_axis_tilt_sigma_deg(0.5);
  config.mutable_model_tolerance()->set_link_position_sigma_mm(0.2);
  absl::StatusOr<RobotSpec> spec = RobotSpecFromProto(config);
  ASSERT_TRUE(spec.ok());
  EXPECT_NEAR(spec->model_tolerance.axis_tilt_sigma_rad, 0.5 * M_PI / 180, 1e-15);
  EXPECT_NEAR(spec->model_tolerance.link_position_sigma_m, 0.0002, 1e-15);
  const v1::RobotConfig back = RobotSpecToProto(*spec);
  EXPECT_NEAR(back.model_tolerance().axis_tilt_sigma_deg(), 0.5, 1e-12);
  EXPECT_NEAR(back.model_tolerance().link_position_sigma_mm(), 0.2, 1e-12);
}

TEST(RobotSpecProtoTest, UnknownExtensionIsAnError) {
  v1::RobotConfig config;
  auto* marker = config.add_markers();
  marker->set_id("m");
  marker->set_extension("nope");
  absl::StatusOr<RobotSpec> spec = RobotSpecFromProto(config);
  EXPECT_EQ(spec.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(spec.status().message(), ::testing::HasSubstr("nope"));
}

TEST(RobotSpecProtoTest, MissingFileNamesThePath) {
  absl::StatusOr<RobotSpec> spec = RobotSpecFromJsonFile("/no/such/robot.json");
  EXPECT_FALSE(spec.ok());
  EXPECT_THAT(spec.status().message(), ::testing::HasSubstr("/no/such/robot.json"));
}

}  // namespace
}  // namespace calib
