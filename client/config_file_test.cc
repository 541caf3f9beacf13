#include "client/config_file.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>

namespace calib::client {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::StartsWith;

constexpr char kYaml[] = R"(# A two-joint hand.
sensors:
  - joint: FFJ3
    kind: HALL
    manual_calibration:
      - {raw: 1200, angle_deg: 0}
      - {raw: 2900.5, angle_deg: 90}
markers:
  - id: "12"
    body: ffdistal
    position_m: [0.0, -0.008, 1e-3]
    position_sigma_m: 0.001
  - id: ff_ext
    extension: ff_rod
    position_sigma_m: 0.0005
extensions:
  - name: ff_rod
    body: ffdistal
    base_m: [0, 0, 0]
    tip_m: [0, 0, 0.05]
    tip_sigma_m: 0.0002
fingertips:
  - {name: th, body: thdistal, position_m: [0, 0, 0.01], radius_m: 0.009}
)";

TEST(ConfigFileTest, ParsesYaml) {
  absl::StatusOr<calib::v1::RobotConfig> config =
      ParseRobotConfig(kYaml, ConfigFormat::kYaml, "hand.yaml");
  ASSERT_TRUE(config.ok()) << config.status();
  ASSERT_EQ(config->sensors_size(), 1);
  EXPECT_EQ(config->sensors(0).joint(), "FFJ3");
  EXPECT_EQ(config->sensors(0).kind(), calib::v1::HALL);
  EXPECT_EQ(config->sensors(0).manual_calibration(1).raw(), 2900.5);
  EXPECT_EQ(config->sensors(0).manual_calibration(1).angle_deg(), 90);
  ASSERT_EQ(config->markers_size(), 2);
  EXPECT_EQ(config->markers(0).id(), "12");
  EXPECT_THAT(config->markers(0).position_m(), ElementsAre(0.0, -0.008, 0.001));
  EXPECT_EQ(config->markers(1).extension(), "ff_rod");
  EXPECT_EQ(config->extensions(0).tip_sigma_m(), 0.0002);
  EXPECT_EQ(config->fingertips(0).radius_m(), 0.009);
}

TEST(ConfigFileTest, ParsesJsonWithProtoOrCamelCaseNames) {
  absl::StatusOr<calib::v1::RobotConfig> config = ParseRobotConfig(
      R"({"markers": [{"id": "12", "body": "b", "position_sigma_m": 0.001}],
          "sensors": [{"joint": "FFJ3", "kind": "POTENTIOMETER",
                       "manualCalibration": [{"raw": 1, "angleDeg": 2}]}]})",
      ConfigFormat::kJson, "hand.json");
  ASSERT_TRUE(config.ok()) << config.status();
  EXPECT_EQ(config->markers(0).id(), "12");
  EXPECT_EQ(config->sensors(0).manual_calibration(0).angle_deg(), 2);
}

TEST(ConfigFileTest, UnquotedNumericIdAsksForQuotes) {
  absl::StatusOr<calib::v1::RobotConfig> config =
      ParseRobotConfig("markers:\n  - body: b\n    id: 12\n", ConfigFormat::kYaml, "hand.yaml");
  ASSERT_FALSE(config.ok());
  EXPECT_EQ(config.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(config.status().message(),
            "hand.yaml:3:9: markers[0].id: 12 reads as a number or boolean, but this field is a "
            "string; quote it: id: \"12\"");
}

TEST(ConfigFileTest, UnknownYamlFieldNamesLineAndKnownFields) {
  absl::StatusOr<calib::v1::RobotConfig> config =
      ParseRobotConfig("markers:\n  - id: a\n    bdy: b\n", ConfigFormat::kYaml, "hand.yaml");
  ASSERT_FALSE(config.ok());
  EXPECT_EQ(config.status().message(),
            "hand.yaml:3:5: unknown field 'markers[0].bdy' (calib.v1.Marker has: id, body, "
            "position_m, position_sigma_m, extension, mocap_label, mocap_index)");
}

TEST(ConfigFileTest, YamlSyntaxErrorNamesLine) {
  absl::StatusOr<calib::v1::RobotConfig> config =
      ParseRobotConfig("markers:\n  - id: [a\n", ConfigFormat::kYaml, "hand.yaml");
  ASSERT_FALSE(config.ok());
  EXPECT_THAT(std::string(config.status().message()), StartsWith("hand.yaml:"));
}

TEST(ConfigFileTest, TypeErrorsNameFile) {
  absl::StatusOr<calib::v1::RobotConfig> config = ParseRobotConfig(
      "markers:\n  - id: a\n    position_sigma_m: big\n", ConfigFormat::kYaml, "hand.yaml");
  ASSERT_FALSE(config.ok());
  EXPECT_THAT(std::string(config.status().message()),
              StartsWith("hand.yaml: not a valid RobotConfig: "));

  config = ParseRobotConfig(R"({"markers": [{"idd": "a"}]})", ConfigFormat::kJson, "hand.json");
  ASSERT_FALSE(config.ok());
  EXPECT_THAT(std::string(config.status().message()),
              StartsWith("hand.json: not a valid RobotConfig: "));
  EXPECT_THAT(std::string(config.status().message()), HasSubstr("idd"));

  config = ParseRobotConfig("{", ConfigFormat::kJson, "hand.json");
  EXPECT_FALSE(config.ok());
}

TEST(ConfigFileTest, EmptyAndNonMappingDocuments) {
  EXPECT_EQ(ParseRobotConfig("  \n", ConfigFormat::kYaml, "c.yaml").status().message(),
            "c.yaml: empty file");
  EXPECT_EQ(ParseRobotConfig("- a\n- b\n", ConfigFormat::kYaml, "c.yaml").status().message(),
            "c.yaml:1:1: expected a mapping with sensors, markers, ...");
}

TEST(YamlToJsonTest, ConvertsScalarsByTheirStyle) {
  absl::StatusOr<std::string> json = YamlToJson(
      "a: 12\nb: '12'\nc: 1.5\nd: true\ne: \"false\"\nf: ~\ng: text\nh: -3e2\ni: [1, x]\n"
      "j: .inf\nk: +7\n",
      "t.yaml");
  ASSERT_TRUE(json.ok()) << json.status();
  EXPECT_EQ(*json,
            R"({"a":12,"b":"12","c":1.5,"d":true,"e":"false","f":null,"g":"text","h":-300.0,)"
            R"("i":[1,"x"],"j":"Infinity","k":7})");
}

TEST(LoadRobotConfigTest, ChoosesFormatByExtensionOrContent) {
  const std::string dir = ::testing::TempDir();
  const std::string json_text = R"({"fingertips": [{"name": "th", "radius_m": 0.01}]})";
  for (const std::string name : {"c.json", "c.yaml", "c.conf"}) {
    const std::string path = dir + "/" + name;
    std::ofstream(path) << json_text;  // JSON is also valid YAML.
    absl::StatusOr<calib::v1::RobotConfig> config = LoadRobotConfig(path);
    ASSERT_TRUE(config.ok()) << name << ": " << config.status();
    EXPECT_EQ(config->fingertips(0).radius_m(), 0.01) << name;
    std::remove(path.c_str());
  }
  absl::StatusOr<calib::v1::RobotConfig> missing = LoadRobotConfig(dir + "/missing.yaml");
  EXPECT_EQ(missing.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(missing.status().message()), HasSubstr("missing.yaml"));
}

}  // namespace
}  // namespace calib::client
