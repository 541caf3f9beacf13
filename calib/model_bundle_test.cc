#include "calib/model_bundle.h"

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "absl/strings/str_cat.h"
#include "calib/compose.h"
#include "calib/robot_spec_proto.h"
#include "calib/testing/builtin_hand.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace calib {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;
using ::testing::Not;

TEST(ModelBundleTest, NormalizesNamesAndRefusesEscapes) {
  EXPECT_EQ(NormalizeModelFileName("./meshes//a.stl").value(), "meshes/a.stl");
  EXPECT_EQ(JoinModelFileName("meshes/", "a.stl").value(), "meshes/a.stl");
  EXPECT_EQ(JoinModelFileName("", "a.stl").value(), "a.stl");
  EXPECT_THAT(std::string(NormalizeModelFileName("../a.stl").status().message()), HasSubstr("\"..\""));
  EXPECT_THAT(NormalizeModelFileName("a/../../b").status().message(), HasSubstr("\"..\""));
  EXPECT_THAT(NormalizeModelFileName("/etc/passwd").status().message(), HasSubstr("absolute"));
  EXPECT_THAT(JoinModelFileName("/usr/share", "a.stl").status().message(), HasSubstr("absolute"));
  EXPECT_THAT(JoinModelFileName("meshes", "/a.stl").status().message(), HasSubstr("absolute"));
  EXPECT_THAT(JoinModelFileName("..", "a.stl").status().message(), HasSubstr("\"..\""));
  EXPECT_THAT(NormalizeModelFileName("a\\b").status().message(), HasSubstr("backslash"));
  EXPECT_FALSE(NormalizeModelFileName("").ok());
  EXPECT_FALSE(NormalizeModelFileName("./").ok());
}

TEST(ModelBundleTest, CheckListsEveryProblem) {
  ModelBundle bundle{.main_name = "hand.xml", .mjcf = "<mujoco/>", .files = {}};
  bundle.files = {{"../up.stl", "x"},      {"/abs.stl", "x"}, {"a.stl", "x"},
                  {"a.stl", "y"},          {"", "x"},         {"./b.stl", "x"},
                  {"empty.stl", ""},       {"big.stl", std::string(200, 'b')}};
  absl::Status s = CheckModelBundle(bundle, {.max_file_bytes = 100, .max_total_bytes = 210});
  ASSERT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(s.message()),
              AllOf(HasSubstr("\"../up.stl\": refers to"), HasSubstr("\"/abs.stl\": refers to"),
                    HasSubstr("\"a.stl\" is given twice"), HasSubstr("file \"\": refers to"),
                    HasSubstr("send it as \"b.stl\""), HasSubstr("\"empty.stl\" is empty"),
                    HasSubstr("\"big.stl\" is 200 bytes"), HasSubstr("(max_total_bytes)")));
  ModelBundle good{.main_name = "hand.xml", .mjcf = "<mujoco/>", .files = {{"m/a.stl", "x"}}};
  EXPECT_TRUE(CheckModelBundle(good, {}).ok()) << "the control passes";
  good.main_name = "dir/hand.xml";
  EXPECT_THAT(std::string(CheckModelBundle(good, {}).message()), HasSubstr("not a plain file name"));
}

TEST(ModelBundleTest, HashIgnoresFileOrderButNotContentOrNames) {
  ModelBundle a{.main_name = "m.xml", .mjcf = "<mujoco/>", .files = {{"a", "1"}, {"b", "2"}}};
  ModelBundle reordered{.main_name = "m.xml", .mjcf = "<mujoco/>", .files = {{"b", "2"}, {"a", "1"}}};
  ModelBundle renamed{.main_name = "m.xml", .mjcf = "<mujoco/>", .files = {{"a", "2"}, {"b", "1"}}};
  ModelBundle moved{.main_name = "m.xml", .mjcf = "<mujoco/>", .files = {{"a1", ""}, {"b", "2"}}};
  EXPECT_EQ(ModelBundleSha256Hex(a).size(), 64u);
  EXPECT_EQ(ModelBundleSha256Hex(a), ModelBundleSha256Hex(reordered));
  EXPECT_NE(ModelBundleSha256Hex(a), ModelBundleSha256Hex(renamed));
  EXPECT_NE(ModelBundleSha256Hex(a), ModelBundleSha256Hex(moved));  // length-prefixed
}

TEST(ModelBundleTest, SplitHandComposesLikeTheBuiltInHand) {
  const ComposedModel& builtin = testing::BuiltinHand();
  const ModelBundle bundle = testing::BuiltinHandBundle();
  ASSERT_TRUE(CheckModelBundle(bundle, {}).ok());
  absl::StatusOr<ComposedModel> c = ComposeModelBundle(bundle, builtin.spec, {});
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(c->model.mj().nmesh, 1);
  EXPECT_EQ(c->model.num_joints(), builtin.model.num_joints());
  EXPECT_EQ(c->model.num_bodies(), builtin.model.num_bodies() + 1);  // bundle_plate
  EXPECT_TRUE(c->model.BodyId("bundle_plate").has_value());
  EXPECT_TRUE(c->dropped.empty());
  EXPECT_EQ(c->sensor_joint_ids.size(), builtin.sensor_joint_ids.size());
}

TEST(ModelBundleTest, EveryUnresolvedReferenceIsListedAndTheDiskIsNeverRead) {
  // The missing files exist on disk, relative to the working directory: a
  // bundle must not find them there.
  const std::filesystem::path cwd = std::filesystem::current_path();
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / absl::StrCat("model_bundle_test_", ::getpid());
  std::filesystem::create_directories(dir / "meshes");
  std::filesystem::create_directories(dir / "parts");
  std::ofstream(dir / "meshes" / "plate.stl", std::ios::binary) << testing::TetrahedronStl();
  std::ofstream(dir / "parts" / "worldbody.xml") << testing::BuiltinHandBundle().files[0].content;
  ModelBundle bundle = testing::BuiltinHandBundle();
  const RobotSpec spec = testing::BuiltinHand().spec;
  bundle.files.clear();
  bundle.mjcf.insert(bundle.mjcf.find("<asset>") + 7,
                     "<texture name=\"t\" type=\"2d\" file=\"../../etc/t.png\"/>");
  std::filesystem::current_path(dir);
  absl::StatusOr<ComposedModel> c = ComposeModelBundle(bundle, spec, {});
  std::filesystem::current_path(cwd);
  std::filesystem::remove_all(dir);
  ASSERT_FALSE(c.ok());
  EXPECT_EQ(c.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(c.status().message()),
              AllOf(HasSubstr("3 file references do not resolve"),
                    HasSubstr("\"parts/worldbody.xml\" is not among the model's files"),
                    HasSubstr("\"meshes/plate.stl\" is not among the model's files"),
                    HasSubstr("outside the model's directory"), HasSubstr("hand.xml:")));
}

TEST(ModelBundleTest, GatherReadsEveryReferenceAndListsAllMissing) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / absl::StrCat("model_bundle_gather_", ::getpid());
  std::filesystem::create_directories(dir / "meshes");
  std::filesystem::create_directories(dir / "parts");
  const ModelBundle source = testing::BuiltinHandBundle();
  std::ofstream(dir / "hand.xml") << source.mjcf;
  for (const ModelBundleFile& f : source.files) {
    std::ofstream(dir / f.name, std::ios::binary) << f.content;
  }
  absl::StatusOr<ModelBundle> gathered = GatherModelBundle((dir / "hand.xml").string(), {});
  ASSERT_TRUE(gathered.ok()) << gathered.status();
  EXPECT_EQ(gathered->main_name, "hand.xml");
  EXPECT_EQ(ModelBundleSha256Hex(*gathered), ModelBundleSha256Hex(source));

  // Two more references to files that are not there: both named.
  std::string main = source.mjcf;
  main.insert(main.find("<asset>") + 7,
              "<mesh name=\"m1\" file=\"gone1.stl\"/><mesh name=\"m2\" file=\"sub/gone2.stl\"/>");
  std::ofstream(dir / "hand.xml") << main;
  absl::StatusOr<ModelBundle> missing = GatherModelBundle((dir / "hand.xml").string(), {});
  ASSERT_FALSE(missing.ok());
  EXPECT_THAT(std::string(missing.status().message()),
              AllOf(HasSubstr("2 file references"), HasSubstr("\"meshes/gone1.stl\" not found"),
                    HasSubstr("\"meshes/sub/gone2.stl\" not found"),
                    Not(HasSubstr("plate.stl"))));
  // A file over the per-file limit is refused before it is read.
  absl::StatusOr<ModelBundle> big =
      GatherModelBundle((dir / "hand.xml").string(), {.max_file_bytes = 100});
  ASSERT_FALSE(big.ok());
  EXPECT_THAT(std::string(big.status().message()), HasSubstr("(max_file_bytes)"));
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace calib
