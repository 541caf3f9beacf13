// Multi-file robot models against the real calibd: a model split into an
// <include> and a mesh file is created with calibctl and calibrated from its
// snapshot; hostile bundles are refused naming the problem with nothing
// stored; a built-in robot keeps its snapshot when models/ changes.
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "calib/model.h"
#include "calib/model_bundle.h"
#include "calib/testing/builtin_hand.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/calibctl_fixture.h"
#include "tests/calibd_process.h"

namespace calib::testing {
namespace {

using ::testing::HasSubstr;
namespace fs = std::filesystem;

std::string Calibctl() {
  const char* path = std::getenv("CALIBCTL");
  return path ? path : "";
}

// Writes the bundle's files under `dir`; returns the main file's path.
std::string WriteBundle(const ModelBundle& bundle, const fs::path& dir) {
  fs::create_directories(dir);
  std::ofstream(dir / bundle.main_name, std::ios::binary) << bundle.mjcf;
  for (const ModelBundleFile& f : bundle.files) {
    fs::create_directories((dir / f.name).parent_path());
    std::ofstream(dir / f.name, std::ios::binary) << f.content;
  }
  return (dir / bundle.main_name).string();
}

v1::Robot ToRobot(const ModelBundle& bundle) {
  v1::Robot robot;
  robot.set_mjcf(bundle.mjcf);
  robot.set_mjcf_file_name(bundle.main_name);
  for (const ModelBundleFile& f : bundle.files) {
    v1::ModelFile* out = robot.add_mjcf_files();
    out->set_name(f.name);
    out->set_content(f.content);
  }
  return robot;
}

class ModelBundleTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (Calibctl().empty()) GTEST_SKIP() << "CALIBCTL not set: run through ctest";
  }

  grpc::Status Create(const CalibdProcess& calibd, const std::string& id, const v1::Robot& robot,
                      v1::Robot* out) {
    grpc::ClientContext context;
    calibd.Authorize(context);
    v1::CreateRobotRequest request;
    request.set_robot_id(id);
    *request.mutable_robot() = robot;
    return calibd.Stub()->CreateRobot(&context, request, out);
  }

  v1::Robot Get(const CalibdProcess& calibd, const std::string& id) {
    grpc::ClientContext context;
    calibd.Authorize(context);
    v1::GetRobotRequest request;
    request.set_name("robots/" + id);
    v1::Robot robot;
    const grpc::Status s = calibd.Stub()->GetRobot(&context, request, &robot);
    EXPECT_TRUE(s.ok()) << s.error_message();
    return robot;
  }

  int RobotCount(const CalibdProcess& calibd) {
    grpc::ClientContext context;
    calibd.Authorize(context);
    v1::ListRobotsRequest request;
    v1::ListRobotsResponse response;
    EXPECT_TRUE(calibd.Stub()->ListRobots(&context, request, &response).ok());
    return response.robots_size();
  }
};

// calibctl simulate --mjcf sends the split hand with its files (as robot
// create does); a calibration job compiles the stored snapshot and succeeds.
TEST_F(ModelBundleTest, MultiFileModelIsCreatedAndCalibrated) {
  const std::string dir = TempDir("bundle_e2e");
  CalibdProcess calibd = CalibdProcess::StartOrDie(dir);
  const ModelBundle bundle = BuiltinHandBundle();
  const std::string main = WriteBundle(bundle, fs::path(dir) / "model");
  std::string text;
  const int code = RunCommand(
      {Calibctl(), "--server", "127.0.0.1:" + std::to_string(calibd.port()), "--token",
       calibd.admin_token(), "simulate", "--mjcf", main, "--config",
       ModelsDir() + "/shadow_hand/robot.json", "--out", dir + "/sim", "--seed", "3",
       "--duration-s", "20", "--loop-duration-s", "10", "--loops", "th-ff,th-mf", "--upload",
       "split-hand"},
      &text);
  ASSERT_EQ(code, 0) << text;

  const v1::Robot robot = Get(calibd, "split-hand");
  EXPECT_EQ(robot.model_snapshot().sha256(), ModelBundleSha256Hex(bundle));
  ASSERT_EQ(robot.model_snapshot().files_size(), 3);
  EXPECT_EQ(robot.model_snapshot().files(0).name(), "hand.xml");
  EXPECT_EQ(robot.model_snapshot().files(1).name(), "meshes/plate.stl");
  EXPECT_EQ(robot.model_snapshot().files(2).name(), "parts/worldbody.xml");
  EXPECT_EQ(robot.mjcf_files_size(), 0) << "contents are in the snapshot, not in each GetRobot";
  absl::StatusOr<Model> shipped = Model::FromFile(ModelsDir() + "/shadow_hand/hand.xml");
  ASSERT_TRUE(shipped.ok()) << shipped.status();
  EXPECT_EQ(robot.model_summary().bodies(), shipped->num_bodies() + 1);  // bundle_plate

  // calibctl robot show prints the files and the hash.
  const int show = RunCommand({Calibctl(), "--server", "127.0.0.1:" + std::to_string(calibd.port()),
                               "--token", calibd.admin_token(), "robot", "show", "split-hand"},
                              &text);
  ASSERT_EQ(show, 0) << text;
  EXPECT_THAT(text, HasSubstr("sha256 " + robot.model_snapshot().sha256()));
  EXPECT_THAT(text, HasSubstr("meshes/plate.stl"));

  auto stub = calibd.Stub();
  v1::CreateCalibrationRequest request;
  request.set_parent("robots/split-hand");
  request.set_calibration_id("c1");
  for (const char* s : {"tracking", "loop-th-ff", "loop-th-mf"}) {
    request.mutable_calibration()->add_sessions(absl::StrCat("robots/split-hand/sessions/", s));
  }
  {
    grpc::ClientContext context;
    calibd.Authorize(context);
    v1::Calibration created;
    const grpc::Status s = stub->CreateCalibration(&context, request, &created);
    ASSERT_TRUE(s.ok()) << s.error_message();
  }
  grpc::ClientContext context;
  calibd.Authorize(context);
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::minutes(8));
  v1::WatchCalibrationRequest watch;
  watch.set_name("robots/split-hand/calibrations/c1");
  auto reader = stub->WatchCalibration(&context, watch);
  v1::Calibration c, last;
  std::vector<v1::CalibrationStage> stages;
  while (reader->Read(&c)) {
    last = c;
    if (stages.empty() || stages.back() != c.current_stage()) stages.push_back(c.current_stage());
  }
  reader->Finish();
  EXPECT_GE(stages.size(), 3u) << "the job ran its stages";
  EXPECT_EQ(last.state(), v1::Calibration::SUCCEEDED) << last.error_message();
}

TEST_F(ModelBundleTest, HostileBundlesAreRefusedNamingTheProblemAndStoreNothing) {
  CalibdProcess calibd = CalibdProcess::StartOrDie(TempDir("bundle_hostile"));
  const ModelBundle good = BuiltinHandBundle();
  v1::RobotConfig config;
  {
    // The built-in config: the split hand has the same joints and bodies.
    v1::Robot builtin;
    builtin.set_builtin_model("shadow_hand");
    v1::Robot out;
    ASSERT_TRUE(Create(calibd, "builtin", builtin, &out).ok());
    config = out.config();
  }
  struct Case {
    std::string what;
    std::function<void(v1::Robot&)> breakit;
    std::string fragment;
  };
  const std::string eight_mib(size_t{8} << 20, 'x');
  std::vector<Case> cases = {
      {"path traversal", [](v1::Robot& r) { r.mutable_mjcf_files(0)->set_name("../up.xml"); },
       "file \"../up.xml\": refers to \"../up.xml\", outside the model's directory"},
      {"absolute path", [](v1::Robot& r) { r.mutable_mjcf_files(0)->set_name("/etc/passwd"); },
       "an absolute path"},
      {"duplicate name", [](v1::Robot& r) { *r.add_mjcf_files() = r.mjcf_files(1); },
       "file \"meshes/plate.stl\" is given twice"},
      {"oversize file",
       [&](v1::Robot& r) { r.mutable_mjcf_files(1)->set_content(eight_mib + "x"); },
       "file \"meshes/plate.stl\" is 8388609 bytes; the limit is 8388608 bytes per file"},
      {"oversize total",
       [&](v1::Robot& r) {
         for (int i = 0; i < 4; ++i) {
           v1::ModelFile* f = r.add_mjcf_files();
           f->set_name(absl::StrCat("big/", i, ".bin"));
           f->set_content(eight_mib);
         }
       },
       "(max_total_bytes)"},
      {"missing files",
       [](v1::Robot& r) { r.clear_mjcf_files(); },
       "2 file references do not resolve"},
      {"empty name", [](v1::Robot& r) { r.mutable_mjcf_files(0)->set_name(""); },
       "an empty file name"},
  };
  for (const Case& c : cases) {
    v1::Robot robot = ToRobot(good);
    *robot.mutable_config() = config;
    c.breakit(robot);
    v1::Robot out;
    const grpc::Status status = Create(calibd, "hostile", robot, &out);
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << c.what;
    EXPECT_THAT(status.error_message(), HasSubstr(c.fragment)) << c.what;
  }
  {
    // Both missing files are named in the one message.
    v1::Robot robot = ToRobot(good);
    *robot.mutable_config() = config;
    robot.clear_mjcf_files();
    v1::Robot out;
    const grpc::Status status = Create(calibd, "hostile", robot, &out);
    EXPECT_THAT(status.error_message(), HasSubstr("\"parts/worldbody.xml\" is not among"));
    EXPECT_THAT(status.error_message(), HasSubstr("\"meshes/plate.stl\" is not among"));
  }
  EXPECT_EQ(RobotCount(calibd), 1) << "only the built-in robot is stored";
  // The control: the good bundle is accepted.
  v1::Robot robot = ToRobot(good);
  *robot.mutable_config() = config;
  v1::Robot out;
  const grpc::Status status = Create(calibd, "good", robot, &out);
  EXPECT_TRUE(status.ok()) << status.error_message();
}

// A built-in robot compiles the model it was created with: editing the
// models directory afterwards changes new robots only, across a restart.
TEST_F(ModelBundleTest, BuiltinRobotKeepsItsSnapshotWhenModelsChange) {
  const std::string dir = TempDir("bundle_builtin");
  const fs::path models = fs::path(dir) / "models";
  fs::create_directories(models);
  fs::copy(fs::path(ModelsDir()) / "shadow_hand", models / "shadow_hand",
           fs::copy_options::recursive);
  // calibd takes --models-dir from $CALIB_MODELS_DIR (calibd_process.cc).
  const std::string shipped = ModelsDir();
  ASSERT_EQ(setenv("CALIB_MODELS_DIR", models.c_str(), 1), 0);
  auto calibd = std::make_unique<CalibdProcess>(CalibdProcess::StartOrDie(dir));
  v1::Robot builtin;
  builtin.set_builtin_model("shadow_hand");
  v1::Robot first;
  ASSERT_TRUE(Create(*calibd, "before", builtin, &first).ok());
  ASSERT_EQ(first.model_snapshot().files_size(), 1);
  EXPECT_EQ(first.model_snapshot().files(0).name(), "hand.xml");

  // One more body: another model.
  const fs::path hand = models / "shadow_hand" / "hand.xml";
  std::string text = ReadWholeFile(hand.string());
  text.insert(text.find("<worldbody>") + std::string("<worldbody>").size(),
              "\n    <body name=\"added_in_edit\"><geom size=\"0.01\"/></body>");
  std::ofstream(hand, std::ios::trunc) << text;
  v1::Robot second;
  ASSERT_TRUE(Create(*calibd, "after", builtin, &second).ok());
  EXPECT_NE(second.model_snapshot().sha256(), first.model_snapshot().sha256());
  EXPECT_EQ(second.model_summary().bodies(), first.model_summary().bodies() + 1);

  calibd->Terminate();
  calibd = std::make_unique<CalibdProcess>(CalibdProcess::StartOrDie(dir));
  ASSERT_EQ(setenv("CALIB_MODELS_DIR", shipped.c_str(), 1), 0);
  const v1::Robot reloaded = Get(*calibd, "before");
  EXPECT_EQ(reloaded.model_snapshot().sha256(), first.model_snapshot().sha256());
  EXPECT_EQ(reloaded.model_summary().bodies(), first.model_summary().bodies());
}

}  // namespace
}  // namespace calib::testing
