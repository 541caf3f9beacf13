#include "calib/model.h"

#include <array>
#include <cmath>
#include <cstdlib>
#include <string>
#include <thread>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace calib {
namespace {

using ::testing::AllOf;
using ::testing::ContainsRegex;
using ::testing::HasSubstr;

constexpr double kPi = 3.14159265358979323846;
constexpr double kDegToRad = kPi / 180.0;
// Geometry is checked to 0.1 mm.
constexpr double kPositionTolM = 1e-4;

using Vec3 = std::array<double, 3>;

Vec3 Add(const Vec3& a, const Vec3& b) { return {a[0] + b[0], a[1] + b[1], a[2] + b[2]}; }
Vec3 Scale(const Vec3& a, double s) { return {a[0] * s, a[1] * s, a[2] * s}; }

// Tests run from the repository root (calib_test); CALIB_MODELS_DIR overrides.
std::string ModelsDir() {
  const char* dir = std::getenv("CALIB_MODELS_DIR");
  return dir != nullptr && dir[0] != '\0' ? dir : "models";
}

std::string HandPath() { return ModelsDir() + "/shadow_hand/hand.xml"; }

// A minimal valid MJCF with one hinge, for the error-path tests to break.
std::string OneJointXml(std::string_view joint_extra, std::string_view body_extra = "") {
  return "<mujoco model=\"one\">\n"                                   // line 1
         "  <compiler boundmass=\"0.001\" boundinertia=\"1e-7\"/>\n"  // line 2
         "  <worldbody>\n"                                            // line 3
         "    <body name=\"link\">\n"                                 // line 4
         "      <joint name=\"j\" type=\"hinge\" " +                  // line 5
         std::string(joint_extra) +
         "/>\n"
         "      <geom type=\"sphere\" size=\"0.01\"/>\n" +  // line 6
         std::string(body_extra) +                          // line 7
         "    </body>\n"
         "  </worldbody>\n"
         "</mujoco>\n";
}

// Joint names in model order with their Shadow ranges (docs/formats.md §1), degrees.
struct ExpectedJoint {
  const char* name;
  double lower_deg;
  double upper_deg;
};
constexpr ExpectedJoint kShadowJoints[] = {
    {"WRJ2", -28, 10}, {"WRJ1", -40, 28},                                        // wrist
    {"FFJ4", -20, 20}, {"FFJ3", -15, 90}, {"FFJ2", 0, 90},   {"FFJ1", 0, 90},    // first
    {"MFJ4", -20, 20}, {"MFJ3", -15, 90}, {"MFJ2", 0, 90},   {"MFJ1", 0, 90},    // middle
    {"RFJ4", -20, 20}, {"RFJ3", -15, 90}, {"RFJ2", 0, 90},   {"RFJ1", 0, 90},    // ring
    {"LFJ5", 0, 45},   {"LFJ4", -20, 20}, {"LFJ3", -15, 90}, {"LFJ2", 0, 90},    // little
    {"LFJ1", 0, 90},                                                             //
    {"THJ5", -60, 60}, {"THJ4", 0, 70},   {"THJ3", -12, 12}, {"THJ2", -40, 40},  // thumb
    {"THJ1", -15, 90},
};

class HandTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto model = Model::FromFile(HandPath());
    ASSERT_TRUE(model.ok()) << model.status();
    model_ = std::make_unique<Model>(*std::move(model));
    auto data = model_->MakeData();
    ASSERT_TRUE(data.ok()) << data.status();
    data_ = *std::move(data);
  }

  void SetJointDeg(const char* joint, double angle_deg) {
    std::optional<int> id = model_->JointId(joint);
    ASSERT_TRUE(id.has_value()) << joint;
    data_->qpos[model_->JointQposAddress(*id)] = angle_deg * kDegToRad;
  }

  void Kinematics() { mj_kinematics(&model_->mj(), data_.get()); }

  // World position of a site (valid after Kinematics()).
  Vec3 Site(const char* name) const {
    std::optional<int> id = model_->SiteId(name);
    EXPECT_TRUE(id.has_value()) << name;
    if (!id.has_value()) return {0, 0, 0};
    const double* p = data_->site_xpos + 3 * *id;
    return {p[0], p[1], p[2]};
  }

  // Site position relative to the palm frame origin (the WRJ1 point). At the
  // zero wrist pose the palm frame is parallel to the world frame.
  Vec3 InPalm(const char* name) const {
    Vec3 site = Site(name);
    Vec3 palm = Site("palm");
    return {site[0] - palm[0], site[1] - palm[1], site[2] - palm[2]};
  }

  std::unique_ptr<Model> model_;
  MjDataPtr data_;
};

void ExpectNear(const Vec3& actual, const Vec3& expected, const char* what) {
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(actual[i], expected[i], kPositionTolM) << what << " coordinate " << i;
  }
}

TEST_F(HandTest, HasTheShadowJointsInOrderWithTheirRanges) {
  ASSERT_EQ(model_->num_joints(), 24);
  EXPECT_EQ(model_->num_qpos(), 24);
  for (int i = 0; i < 24; ++i) {
    const ExpectedJoint& expected = kShadowJoints[i];
    SCOPED_TRACE(expected.name);
    EXPECT_EQ(model_->JointName(i), expected.name);
    EXPECT_EQ(model_->JointId(expected.name), i);
    EXPECT_EQ(model_->GetJointType(i), JointType::kHinge);
    JointRange range = model_->GetJointRange(i);
    EXPECT_TRUE(range.limited);
    EXPECT_NEAR(range.lower, expected.lower_deg * kDegToRad, 1e-9);
    EXPECT_NEAR(range.upper, expected.upper_deg * kDegToRad, 1e-9);
  }
}

TEST_F(HandTest, WithGeometryEditsACopyOnly) {
  const int distal = *model_->BodyId("ffdistal");
  absl::StatusOr<Model> moved = model_->WithGeometry(
      [&](mjModel& m) { m.body_pos[3 * distal + 0] += 0.001; }, " (moved)");
  ASSERT_TRUE(moved.ok()) << moved.status();
  EXPECT_EQ(moved->source_name(), model_->source_name() + " (moved)");
  EXPECT_EQ(moved->BodyId("ffdistal"), distal);
  auto moved_data = moved->MakeData();
  ASSERT_TRUE(moved_data.ok());
  mj_kinematics(&moved->mj(), moved_data->get());
  mj_kinematics(&model_->mj(), data_.get());
  // The copy's distal body moved 1 mm along its parent's x (parallel to the
  // world's at the zero pose); the original did not change.
  EXPECT_NEAR((*moved_data)->xpos[3 * distal] - data_->xpos[3 * distal], 0.001, 1e-12);
  EXPECT_NEAR((*moved_data)->xpos[3 * distal + 1], data_->xpos[3 * distal + 1], 1e-12);
}

TEST_F(HandTest, LooksUpBodiesAndSitesByName) {
  EXPECT_EQ(model_->BodyId("world"), 0);
  ASSERT_TRUE(model_->BodyId("forearm").has_value());
  // The forearm is fixed: a child of the world with no joint.
  EXPECT_EQ(model_->mj().body_parentid[*model_->BodyId("forearm")], 0);
  EXPECT_EQ(model_->mj().body_jntnum[*model_->BodyId("forearm")], 0);
  for (const char* body : {"ffdistal", "mfdistal", "rfdistal", "lfdistal", "thdistal", "palm"}) {
    EXPECT_TRUE(model_->BodyId(body).has_value()) << body;
  }
  for (const char* site : {"ff_tip", "mf_tip", "rf_tip", "lf_tip", "th_tip", "ff_knuckle",
                           "mf_knuckle", "rf_knuckle", "lf_knuckle"}) {
    std::optional<int> id = model_->SiteId(site);
    ASSERT_TRUE(id.has_value()) << site;
    EXPECT_EQ(model_->SiteName(*id), site);
  }
  EXPECT_EQ(model_->JointId("FFJ9"), std::nullopt);
  EXPECT_EQ(model_->BodyId(""), std::nullopt);
  EXPECT_EQ(model_->SiteId("FF_TIP"), std::nullopt);  // case-sensitive
  EXPECT_EQ(model_->JointBodyId(*model_->JointId("FFJ1")), *model_->BodyId("ffdistal"));
  EXPECT_EQ(model_->source_name(), HandPath());
  EXPECT_EQ(model_->num_bodies(), model_->mj().nbody);
  EXPECT_EQ(model_->num_sites(), model_->mj().nsite);
}

// docs/formats.md §1 geometry, computed here independently of the MJCF.
TEST_F(HandTest, ZeroPoseMatchesFieldNotesGeometry) {
  Kinematics();
  constexpr double kFingerLengthM = 0.045 + 0.025 + 0.026;  // proximal + middle + distal
  const Vec3 up = {0, 0, 1};

  ExpectNear(InPalm("wrist"), {0, 0, -0.034}, "WRJ2 -> WRJ1");

  struct Finger {
    const char* knuckle_site;
    const char* tip_site;
    Vec3 knuckle_m;
  };
  const Finger fingers[] = {
      {"ff_knuckle", "ff_tip", {0.033, 0, 0.095}},
      {"mf_knuckle", "mf_tip", {0.011, 0, 0.099}},
      {"rf_knuckle", "rf_tip", {-0.011, 0, 0.095}},
      // LF: metacarpal at (-0.033, 0, 0.0207), knuckle 0.0658 further along z.
      {"lf_knuckle", "lf_tip", Add({-0.033, 0, 0.0207}, Scale(up, 0.0658))},
  };
  for (const Finger& f : fingers) {
    ExpectNear(InPalm(f.knuckle_site), f.knuckle_m, f.knuckle_site);
    ExpectNear(InPalm(f.tip_site), Add(f.knuckle_m, Scale(up, kFingerLengthM)), f.tip_site);
  }
  ExpectNear(InPalm("lf_metacarpal"), {-0.033, 0, 0.0207}, "lf_metacarpal");

  // Thumb: base tilted 45 deg about y, so the thumb runs along (sin 45, 0, cos 45).
  const Vec3 thumb_base = {0.034, -0.0086, 0.029};
  const Vec3 thumb_dir = {std::sin(45 * kDegToRad), 0, std::cos(45 * kDegToRad)};
  const Vec3 hub = Add(thumb_base, Scale(thumb_dir, 0.038));
  const Vec3 ip = Add(hub, Scale(thumb_dir, 0.032));
  ExpectNear(InPalm("th_base"), thumb_base, "th_base");
  ExpectNear(InPalm("th_hub"), hub, "th_hub");
  ExpectNear(InPalm("th_ip"), ip, "th_ip");
  ExpectNear(InPalm("th_tip"), Add(ip, Scale(thumb_dir, 0.0275)), "th_tip");
}

// The sign conventions documented in hand.xml.
TEST_F(HandTest, PositiveFlexionBendsTowardThePalm) {
  SetJointDeg("FFJ3", 90);
  Kinematics();
  // The whole finger now points to -y (palm side) from the knuckle.
  Vec3 knuckle = InPalm("ff_knuckle");
  ExpectNear(InPalm("ff_tip"), Add(knuckle, {0, -0.096, 0}), "ff_tip at FFJ3 = 90");

  SetJointDeg("FFJ3", 0);
  SetJointDeg("FFJ2", 90);
  Kinematics();
  ExpectNear(InPalm("ff_tip"), Add(knuckle, {0, -0.051, 0.045}), "ff_tip at FFJ2 = 90");
}

TEST_F(HandTest, KnuckleSignsFollowShadow) {
  SetJointDeg("FFJ4", 20);
  SetJointDeg("MFJ4", 20);
  SetJointDeg("RFJ4", 20);
  SetJointDeg("LFJ4", 20);
  Kinematics();
  // FF, RF, LF move toward the middle finger; MF toward the ring finger.
  EXPECT_LT(InPalm("ff_tip")[0], InPalm("ff_knuckle")[0] - 0.02);
  EXPECT_LT(InPalm("mf_tip")[0], InPalm("mf_knuckle")[0] - 0.02);
  EXPECT_GT(InPalm("rf_tip")[0], InPalm("rf_knuckle")[0] + 0.02);
  EXPECT_GT(InPalm("lf_tip")[0], InPalm("lf_knuckle")[0] + 0.02);
}

TEST_F(HandTest, WristThumbAndMetacarpalSigns) {
  SetJointDeg("WRJ1", 20);  // flexion: the palm tips toward -y
  SetJointDeg("LFJ5", 30);  // cups the palm: LF knuckle toward -y
  SetJointDeg("THJ4", 45);  // thumb swings toward the palm side
  Kinematics();
  EXPECT_LT(Site("mf_knuckle")[1], -0.02);
  EXPECT_LT(InPalm("lf_knuckle")[1], -0.01);
  EXPECT_LT(InPalm("th_tip")[1], -0.04);

  SetJointDeg("WRJ1", 0);
  SetJointDeg("WRJ2", 10);  // radial deviation: fingers toward the thumb (+x)
  Kinematics();
  EXPECT_GT(Site("mf_knuckle")[0], 0.011 + 0.01);
}

TEST(ModelTest, MalformedXmlNamesSourceAndLine) {
  const std::string xml =
      "<mujoco>\n"
      "  <worldbody>\n"
      "    <body name=\"a\">\n"
      "  </worldbody>\n"
      "</mujoco>\n";
  auto model = Model::FromXmlString(xml, "robots/broken-1");
  ASSERT_FALSE(model.ok());
  EXPECT_EQ(model.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(model.status().message()),
              AllOf(HasSubstr("robots/broken-1"), ContainsRegex("[Ll]ine( number)?[ =]*[0-9]+")));
}

TEST(ModelTest, UnknownAttributeFailsCleanly) {
  auto model = Model::FromXmlString(OneJointXml("wobble=\"1\""), "bad-attribute.xml");
  ASSERT_FALSE(model.ok());
  EXPECT_EQ(model.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(model.status().message()),
              AllOf(HasSubstr("bad-attribute.xml"), HasSubstr("wobble"), HasSubstr("line 5")));
}

TEST(ModelTest, UnknownElementFailsCleanly) {
  auto model = Model::FromXmlString(OneJointXml("", "      <wobble/>\n"), "bad-element.xml");
  ASSERT_FALSE(model.ok());
  EXPECT_EQ(model.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(model.status().message()),
              AllOf(HasSubstr("bad-element.xml"), HasSubstr("wobble"), HasSubstr("line 7")));
}

TEST(ModelTest, CompileErrorFailsCleanly) {
  // Two joints with one name pass the schema but fail to compile.
  auto model = Model::FromXmlString(OneJointXml("", "      <joint name=\"j\"/>\n"), "dup.xml");
  ASSERT_FALSE(model.ok());
  EXPECT_EQ(model.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(model.status().message()), HasSubstr("dup.xml"));
}

TEST(ModelTest, DocumentsMustNotReferToFiles) {
  // A document from the network must not make the loader read local files.
  const std::string include =
      "<mujoco>\n"
      "  <include file=\"/etc/hostname\"/>\n"
      "</mujoco>\n";
  auto model = Model::FromXmlString(include, "uploaded");
  ASSERT_FALSE(model.ok());
  EXPECT_EQ(model.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(
      std::string(model.status().message()),
      AllOf(HasSubstr("uploaded"), HasSubstr("<include> at line 2"), HasSubstr("self-contained")));

  const std::string mesh =
      "<mujoco>\n"
      "  <asset>\n"
      "    <mesh name=\"m\" file=\"../../secret.stl\"/>\n"
      "  </asset>\n"
      "</mujoco>\n";
  model = Model::FromXmlString(mesh, "uploaded");
  ASSERT_FALSE(model.ok());
  EXPECT_THAT(std::string(model.status().message()), HasSubstr("<mesh> at line 3"));
}

TEST(ModelTest, EmptyAndNulDocumentsAreRejected) {
  auto empty = Model::FromXmlString("", "empty.xml");
  ASSERT_FALSE(empty.ok());
  EXPECT_EQ(empty.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(empty.status().message()), HasSubstr("empty.xml"));

  std::string with_nul = OneJointXml("");
  with_nul.insert(10, 1, '\0');
  auto nul = Model::FromXmlString(with_nul, "nul.xml");
  ASSERT_FALSE(nul.ok());
  EXPECT_EQ(nul.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(nul.status().message()), HasSubstr("NUL"));
}

// A chain of `bodies` bodies, each with a hinge and a geom.
std::string ChainXml(int bodies) {
  std::string xml = "<mujoco><worldbody>";
  for (int i = 0; i < bodies; ++i) {
    xml += "<body name=\"b" + std::to_string(i) +
           "\"><joint type=\"hinge\"/><geom size=\"0.01\"/>";
  }
  for (int i = 0; i < bodies; ++i) xml += "</body>";
  return xml + "</worldbody></mujoco>";
}

// Oversized documents are refused before MuJoCo compiles them (which holds a
// process-wide lock), naming the limit.
TEST(ModelTest, DocumentsOverTheSizeLimitsAreRefusedNamingTheLimit) {
  const MjcfLimits limits{.max_bytes = 1 << 20, .max_bodies = 50, .max_joints = 40,
                          .max_elements = 200};
  ASSERT_TRUE(limits.Validate().ok());
  EXPECT_TRUE(Model::FromXmlString(ChainXml(40), "ok.xml", limits).ok());

  auto bodies = Model::FromXmlString(ChainXml(51), "big.xml", {.max_bodies = 50});
  EXPECT_EQ(bodies.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(bodies.status().message(),
            "big.xml: MJCF has more than 50 <body> elements; the limit is 50 (max_bodies)");
  auto joints = Model::FromXmlString(ChainXml(41), "big.xml", limits);
  EXPECT_THAT(joints.status().message(), HasSubstr("more than 40 <joint> elements; the limit is "
                                                   "40 (max_joints)"));
  auto elements = Model::FromXmlString(ChainXml(45), "big.xml",
                                       {.max_bodies = 1000, .max_joints = 1000, .max_elements = 100});
  EXPECT_THAT(elements.status().message(), HasSubstr("(max_elements)"));
  auto bytes = Model::FromXmlString(ChainXml(10), "big.xml", {.max_bytes = 100});
  EXPECT_THAT(bytes.status().message(), HasSubstr("bytes; the limit is 100 (max_bytes)"));
  // A composite generates its bodies from one element.
  const std::string composite =
      "<mujoco><worldbody><composite type=\"grid\" count=\"100 100 1\" spacing=\"0.01\">"
      "<geom size=\"0.001\"/></composite></worldbody></mujoco>";
  auto grid = Model::FromXmlString(composite, "grid.xml");
  EXPECT_THAT(grid.status().message(), HasSubstr("(max_bodies)"));

  // The defaults hold a 100k-body document off MuJoCo (which took 115 s).
  auto huge = Model::FromXmlString(ChainXml(100000), "huge.xml");
  EXPECT_THAT(huge.status().message(), HasSubstr("the limit is"));

  EXPECT_EQ(MjcfLimits{.max_joints = 0}.Validate().message(), "max_joints is 0; must be >= 1");
}

// A few bytes of <size>, <texture> or <hfield> can ask MuJoCo for gigabytes
// (it compiles under a process-wide lock and makes an mjData while doing so):
// the declared arrays are summed and capped before MuJoCo sees them.
TEST(ModelTest, DocumentsDeclaringHugeArraysAreRefusedNamingTheAttribute) {
  auto with = [](const std::string& element) {
    return "<mujoco>" + element +
           "<worldbody><body name=\"a\"><joint name=\"j\"/><geom size=\"0.1\"/></body>"
           "</worldbody></mujoco>";
  };
  auto userdata = Model::FromXmlString(with("<size nuserdata=\"100000000\"/>"), "u.xml");
  EXPECT_EQ(userdata.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(userdata.status().message(),
            "u.xml: MJCF declares arrays of 800000000 bytes (the largest: <size nuserdata> at "
            "line 1); the limit is 268435456 bytes (max_array_bytes)");
  for (const std::string& element :
       {std::string("<size njmax=\"20000\"/>"), std::string("<size nstack=\"2000000000\"/>"),
        std::string("<size nconmax=\"1000000\"/>"), std::string("<size nkey=\"1000000\"/>"),
        std::string("<size nuser_body=\"10000000\"/>"),
        std::string("<asset><texture name=\"t\" builtin=\"checker\" width=\"8000\" "
                    "height=\"8000\"/></asset>"),
        std::string("<asset><hfield name=\"h\" nrow=\"10000\" ncol=\"10000\" "
                    "size=\"1 1 1 1\"/></asset>")}) {
    auto model = Model::FromXmlString(with(element), "big.xml");
    EXPECT_THAT(model.status().message(), HasSubstr("(max_array_bytes)")) << element;
  }
  // Ordinary sizes compile; the limit is a sum over the document.
  const std::string ordinary =
      "<size njmax=\"1000\" nconmax=\"200\" nstack=\"3000000\" nkey=\"2\"/><asset><texture "
      "name=\"t\" type=\"2d\" builtin=\"checker\" width=\"512\" height=\"512\"/></asset>";
  EXPECT_TRUE(Model::FromXmlString(with(ordinary), "ok.xml").ok());
  EXPECT_THAT(Model::FromXmlString(with(ordinary), "ok.xml", {.max_array_bytes = 20 << 20})
                  .status()
                  .message(),
              HasSubstr("(the largest: <size nstack> at line 1)"));
  // A length MuJoCo would read as a number but this check cannot is refused.
  auto odd = Model::FromXmlString(with("<size nstack=\"1e9\"/>"), "odd.xml");
  EXPECT_THAT(odd.status().message(),
              HasSubstr("<size> at line 1 sizes an array by an attribute that is not an integer"));
  // The same checks without compiling.
  EXPECT_TRUE(CheckMjcfDocument(with(ordinary), "ok.xml").ok());
  EXPECT_EQ(CheckMjcfDocument(with("<size nuserdata=\"100000000\"/>"), "u.xml"),
            userdata.status());
  EXPECT_EQ(MjcfLimits{.max_array_bytes = 0}.Validate().message(),
            "max_array_bytes is 0; must be >= 1");
}

// MuJoCo loads a <robot> root as URDF; the composer, and so every job,
// takes MJCF only, so the document check refuses it (found by the MJCF
// fuzzer: an 84-byte input whose first element was <robot>).
TEST(ModelTest, NonMujocoRootIsRefused) {
  const char* urdf = "<robot name=\"r\"><link name=\"base\"/></robot>";
  absl::StatusOr<Model> m = Model::FromXmlString(urdf, "r.urdf");
  ASSERT_FALSE(m.ok());
  EXPECT_EQ(m.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(m.status().message(),
              HasSubstr("r.urdf: the root element must be <mujoco>, not <robot>"));
  EXPECT_EQ(CheckMjcfDocument(urdf, "r.urdf"), m.status());
}

TEST(ModelTest, LoadsFromStringAndReportsCounts) {
  auto model = Model::FromXmlString(OneJointXml("range=\"-1 1\" limited=\"true\""), "one");
  ASSERT_TRUE(model.ok()) << model.status();
  EXPECT_EQ(model->num_joints(), 1);
  EXPECT_EQ(model->num_bodies(), 2);  // world + link
  EXPECT_EQ(model->num_sites(), 0);
  EXPECT_EQ(model->GetJointType(0), JointType::kHinge);
  JointRange range = model->GetJointRange(0);
  EXPECT_TRUE(range.limited);
  EXPECT_DOUBLE_EQ(range.lower, -1 * kDegToRad);  // MJCF default: degrees
  EXPECT_DOUBLE_EQ(range.upper, 1 * kDegToRad);

  // Moving keeps the model and its indexes.
  Model moved = *std::move(model);
  EXPECT_EQ(moved.JointId("j"), 0);
  EXPECT_TRUE(moved.MakeData().ok());
}

TEST(ModelTest, MissingFileIsNotFound) {
  auto model = Model::FromFile(ModelsDir() + "/no_such_model/hand.xml");
  ASSERT_FALSE(model.ok());
  EXPECT_EQ(model.status().code(), absl::StatusCode::kNotFound);
}

TEST(ModelTest, GuardTurnsMujocoErrorsIntoStatus) {
  absl::Status direct = GuardMujoco("direct", [] { mju_error("boom from test"); });
  EXPECT_EQ(direct.code(), absl::StatusCode::kInternal);
  EXPECT_THAT(std::string(direct.message()),
              AllOf(HasSubstr("direct"), HasSubstr("boom from test")));

  // Through MuJoCo's own C code: an impossible allocation calls mju_error.
  void* pointer = nullptr;
  absl::Status alloc = GuardMujoco("mju_malloc", [&] { pointer = mju_malloc(size_t{1} << 62); });
  EXPECT_EQ(alloc.code(), absl::StatusCode::kInternal);
  EXPECT_EQ(pointer, nullptr);

  EXPECT_TRUE(GuardMujoco("nothing", [] {}).ok());
}

TEST(ModelTest, LoadsConcurrently) {
  // Servers load models on request threads; loads must not interfere.
  const std::string good = OneJointXml("");
  const std::string bad = OneJointXml("wobble=\"1\"");
  std::vector<absl::Status> results(4);
  std::vector<std::thread> threads;
  for (int i = 0; i < 4; ++i) {
    threads.emplace_back([&, i] {
      for (int round = 0; round < 4 && results[i].ok(); ++round) {
        const bool expect_ok = (i + round) % 2 == 0;
        auto model = Model::FromXmlString(expect_ok ? good : bad, "concurrent");
        if (model.ok() != expect_ok) results[i] = absl::InternalError(model.status().ToString());
      }
    });
  }
  for (std::thread& thread : threads) thread.join();
  for (const absl::Status& result : results) EXPECT_TRUE(result.ok()) << result;
}

TEST(ModelTest, FindsBuiltinModels) {
  auto paths = FindBuiltinModel(ModelsDir(), "shadow_hand");
  ASSERT_TRUE(paths.ok()) << paths.status();
  EXPECT_EQ(paths->mjcf_path, ModelsDir() + "/shadow_hand/hand.xml");
  EXPECT_EQ(paths->config_path, ModelsDir() + "/shadow_hand/robot.json");
  EXPECT_TRUE(Model::FromFile(paths->mjcf_path).ok());
  EXPECT_TRUE(ReadFileToString(paths->config_path).ok());

  EXPECT_EQ(FindBuiltinModel(ModelsDir(), "no_such_model").status().code(),
            absl::StatusCode::kNotFound);
  for (const char* bad : {"", "../models", "shadow_hand/..", "a/b", "-rf", "hand.xml"}) {
    EXPECT_EQ(FindBuiltinModel(ModelsDir(), bad).status().code(),
              absl::StatusCode::kInvalidArgument)
        << bad;
  }
}

}  // namespace
}  // namespace calib
