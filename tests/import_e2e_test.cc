// The lab's files read on the server, through the generated stubs against
// the real calibd: ImportMocap stores exactly the batches `calibctl upload
// --mocap` sends for the same C3D file (re-importing them over an upload
// finds every one a duplicate), resumes by repetition, and refuses bad files,
// options, callers and sizes with nothing stored; ImportManualCalibration
// turns a Shadow calibration.yaml into a config CreateRobot accepts.
#include <string>
#include <vector>

#include "calib/io/c3d.h"
#include "formats/batching.h"
#include "formats/c3d_mocap.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/calibctl_fixture.h"
#include "tests/calibd_process.h"
#include "tests/test_data.h"

namespace calib::testing {
namespace {

using ::testing::HasSubstr;

constexpr char kSample[] = "tests/data/c3d/Eb015pr.c3d";  // 450 frames at 50 Hz, 26 points
constexpr char kShadowData[] = "formats/testdata/shadow/";
constexpr int64_t kFramesPerBatch = 100;

// The built-in hand's config with its markers mapped to the sample's points:
// markers 0 and 1 by label ("RFT1", and "rft2", which matches "RFT2" only
// ignoring case), the rest by index (points 4..26; point 3 is left over).
v1::RobotConfig SampleConfig() {
  v1::RobotConfig config = BuiltinConfig();
  for (int k = 0; k < config.markers_size(); ++k) {
    v1::Marker* marker = config.mutable_markers(k);
    if (k < 2) {
      marker->set_mocap_label(k == 0 ? "RFT1" : "rft2");
    } else {
      marker->set_mocap_index(k + 2);
    }
  }
  return config;
}

struct ImportCall {
  grpc::Status status;
  v1::ImportMocapResponse response;
};

class ImportTest : public ::testing::Test {
 protected:
  void SetUp() override {
    calibd_ = std::make_unique<CalibdProcess>(
        CalibdProcess::StartOrDie(TempDir("import"), {"--max-import-mb", "1"}));
    stub_ = calibd_->Stub();
    CreateRobot("hand-1", SampleConfig());
    CreateSession("s1");
    sample_ = ReadWholeFile(kSample);
    ASSERT_GT(sample_.size(), 300000u);
  }

  void CreateRobot(const std::string& id, const v1::RobotConfig& config) {
    grpc::ClientContext context;
    calibd_->Authorize(context);
    v1::CreateRobotRequest request;
    request.set_robot_id(id);
    request.mutable_robot()->set_builtin_model("shadow_hand");
    *request.mutable_robot()->mutable_config() = config;
    v1::Robot created;
    grpc::Status status = stub_->CreateRobot(&context, request, &created);
    ASSERT_TRUE(status.ok()) << status.error_message();
  }

  void CreateSession(const std::string& id, const std::string& robot = "hand-1") {
    grpc::ClientContext context;
    calibd_->Authorize(context);
    v1::CreateSessionRequest create;
    create.set_parent("robots/" + robot);
    create.set_session_id(id);
    create.mutable_session()->set_kind(v1::Session::TRACKING);
    v1::Session out;
    ASSERT_TRUE(stub_->CreateSession(&context, create, &out).ok());
  }

  static std::string Session(const std::string& id) { return "robots/hand-1/sessions/" + id; }

  static v1::ImportMocapRequest Header(const std::string& session) {
    v1::ImportMocapRequest header;
    header.set_session(session);
    header.set_format(v1::ImportMocapRequest::C3D);
    header.set_file_name("Eb015pr.c3d");
    header.set_mocap_frames_per_batch(kFramesPerBatch);
    return header;
  }

  // Streams `bytes` in `chunk_bytes` pieces, the first with `header`.
  ImportCall Import(v1::ImportMocapRequest header, const std::string& bytes,
                    const std::string& token = "", size_t chunk_bytes = 64 << 10) {
    grpc::ClientContext context;
    CalibdProcess::AuthorizeWith(context, token.empty() ? calibd_->admin_token() : token);
    ImportCall call;
    std::unique_ptr<grpc::ClientWriter<v1::ImportMocapRequest>> writer =
        stub_->ImportMocap(&context, &call.response);
    size_t offset = 0;
    v1::ImportMocapRequest message = std::move(header);
    do {
      message.set_chunk(bytes.substr(offset, chunk_bytes));
      offset += chunk_bytes;
      if (!writer->Write(message)) break;  // the server has finished the call
      message.Clear();
    } while (offset < bytes.size());
    writer->WritesDone();
    call.status = writer->Finish();
    return call;
  }

  v1::UploadStatus Status(const std::string& id) {
    return GetUploadStatus(*stub_, calibd_->admin_token(), Session(id));
  }

  // The batches calibctl uploads for the sample: its reader, mapping and
  // batching (formats/), at the same batch size.
  std::vector<v1::SampleBatch> ClientBatches() const {
    absl::StatusOr<io::C3dFile> c3d = io::ReadC3d(sample_, "Eb015pr.c3d");
    EXPECT_TRUE(c3d.ok()) << c3d.status();
    absl::StatusOr<formats::C3dMocap> mocap =
        formats::MapC3dToMarkers(*c3d, formats::MarkerSources(SampleConfig()), "Eb015pr.c3d");
    EXPECT_TRUE(mocap.ok()) << mocap.status();
    formats::SampleBatcher batcher(&mocap->table, nullptr, kFramesPerBatch);
    std::vector<v1::SampleBatch> batches;
    for (int64_t i = 0; i < batcher.num_batches(); ++i) batches.push_back(batcher.Batch(i));
    return batches;
  }

  std::unique_ptr<CalibdProcess> calibd_;
  std::unique_ptr<v1::CalibService::Stub> stub_;
  std::string sample_;
};

TEST_F(ImportTest, StoresExactlyTheBatchesCalibctlUploads) {
  ImportCall call = Import(Header(Session("s1")), sample_);
  ASSERT_TRUE(call.status.ok()) << call.status.error_message();
  const v1::ImportMocapResponse& r = call.response;
  EXPECT_EQ(r.session(), Session("s1"));
  EXPECT_EQ(r.first_seq(), 0);
  EXPECT_EQ(r.next_seq(), 5);  // 450 frames, 100 per batch
  EXPECT_EQ(r.batches(), 5);
  EXPECT_EQ(r.duplicate_batches(), 0);
  EXPECT_EQ(r.mocap_frames(), 450);
  EXPECT_DOUBLE_EQ(r.rate_hz(), 50);
  EXPECT_DOUBLE_EQ(r.first_timestamp_s(), 0);
  EXPECT_NEAR(r.last_timestamp_s(), 449.0 / 50, 1e-9);
  ASSERT_EQ(r.matches_size(), 25);
  EXPECT_EQ(r.matches(0).label(), "RFT1");
  EXPECT_EQ(r.matches(0).by(), v1::ImportMocapResponse::MarkerMatch::MOCAP_LABEL);
  EXPECT_TRUE(r.matches(1).ignoring_case());
  EXPECT_EQ(r.matches(2).point(), 4);
  EXPECT_EQ(r.matches(2).by(), v1::ImportMocapResponse::MarkerMatch::MOCAP_INDEX);
  EXPECT_EQ(r.unmapped_points(), 1);
  EXPECT_EQ(r.session_mocap_frames(), 450);

  // Byte for byte what the client-side path makes of the file.
  const std::vector<v1::SampleBatch> expected = ClientBatches();
  const std::vector<v1::SampleBatch> stored =
      ReadAllBatches(*stub_, calibd_->admin_token(), Session("s1"));
  ASSERT_EQ(stored.size(), expected.size());
  for (size_t i = 0; i < stored.size(); ++i) {
    EXPECT_EQ(stored[i].SerializeAsString(), expected[i].SerializeAsString()) << "batch " << i;
  }

  // The same file uploaded as calibctl does, then imported over it from seq
  // 0: every batch is a duplicate, nothing more is stored.
  CreateSession("s2");
  UploadOutcome upload = UploadBatches(*stub_, calibd_->admin_token(), Session("s2"), expected);
  ASSERT_TRUE(upload.status.ok()) << upload.status.error_message();
  v1::ImportMocapRequest again = Header(Session("s2"));
  again.set_start_seq(0);
  call = Import(again, sample_, "", /*chunk_bytes=*/100000);
  ASSERT_TRUE(call.status.ok()) << call.status.error_message();
  EXPECT_EQ(call.response.duplicate_batches(), 5);
  EXPECT_EQ(call.response.next_seq(), 5);
  EXPECT_EQ(Status("s2").next_seq(), 5);
  EXPECT_EQ(Status("s2").mocap_frames(), 450);
}

TEST_F(ImportTest, AnInterruptedImportCompletesByRepeatingIt) {
  // Two of the five batches are stored (as if the import had been cut off
  // after their commits).
  std::vector<v1::SampleBatch> first_two = ClientBatches();
  first_two.resize(2);
  ASSERT_TRUE(UploadBatches(*stub_, calibd_->admin_token(), Session("s1"), first_two).status.ok());

  // Without start_seq the import would append after them: the file's
  // timestamps go back in time, storage refuses it, and nothing is stored.
  ImportCall call = Import(Header(Session("s1")), sample_);
  EXPECT_EQ(call.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(call.status.error_message(), HasSubstr("none of this import's batches is stored"));
  EXPECT_THAT(call.status.error_message(), HasSubstr("start_seq=2"));
  EXPECT_EQ(Status("s1").next_seq(), 2);

  // Repeated from seq 0, it completes the session.
  v1::ImportMocapRequest header = Header(Session("s1"));
  header.set_start_seq(0);
  call = Import(header, sample_);
  ASSERT_TRUE(call.status.ok()) << call.status.error_message();
  EXPECT_EQ(call.response.batches(), 5);
  EXPECT_EQ(call.response.duplicate_batches(), 2);
  EXPECT_EQ(Status("s1").next_seq(), 5);
  EXPECT_EQ(Status("s1").mocap_frames(), 450);
}

TEST_F(ImportTest, RefusesBadFilesAndOptionsWithNothingStored) {
  struct Case {
    std::string what;
    v1::ImportMocapRequest header;
    std::string bytes;
    grpc::StatusCode code;
    std::string fragment;
  };
  std::vector<Case> cases;
  cases.push_back({"truncated file", Header(Session("s1")), sample_.substr(0, 20000),
                   grpc::StatusCode::INVALID_ARGUMENT, "Eb015pr.c3d"});
  cases.push_back({"not a C3D file", Header(Session("s1")), std::string(5000, 'x'),
                   grpc::StatusCode::INVALID_ARGUMENT, "Eb015pr.c3d"});
  cases.push_back({"over --max-import-mb", Header(Session("s1")), std::string(1200000, 'x'),
                   grpc::StatusCode::RESOURCE_EXHAUSTED, "--max-import-mb"});
  v1::ImportMocapRequest no_format = Header(Session("s1"));
  no_format.clear_format();
  cases.push_back({"no format", no_format, sample_, grpc::StatusCode::INVALID_ARGUMENT,
                   "format: FORMAT_UNSPECIFIED"});
  v1::ImportMocapRequest no_session = Header("");
  cases.push_back({"no session", no_session, sample_, grpc::StatusCode::INVALID_ARGUMENT,
                   "session"});
  v1::ImportMocapRequest unknown = Header("robots/hand-1/sessions/nope");
  cases.push_back({"unknown session", unknown, sample_, grpc::StatusCode::NOT_FOUND, "nope"});
  v1::ImportMocapRequest negative = Header(Session("s1"));
  negative.set_start_seq(-3);
  cases.push_back({"negative start_seq", negative, sample_, grpc::StatusCode::INVALID_ARGUMENT,
                   "start_seq: -3"});
  v1::ImportMocapRequest huge = Header(Session("s1"));
  huge.set_mocap_frames_per_batch(1000000);
  cases.push_back({"frames per batch", huge, sample_, grpc::StatusCode::INVALID_ARGUMENT,
                   "mocap_frames_per_batch: 1000000"});
  for (const Case& c : cases) {
    ImportCall call = Import(c.header, c.bytes);
    EXPECT_EQ(call.status.error_code(), c.code) << c.what << ": " << call.status.error_message();
    EXPECT_THAT(call.status.error_message(), HasSubstr(c.fragment)) << c.what;
    EXPECT_EQ(Status("s1").next_seq(), 0) << c.what;
  }

  // Another robot's token may not write hand-1's sessions.
  CreateRobot("hand-2", SampleConfig());
  ImportCall call = Import(Header(Session("s1")), sample_, calibd_->CreateToken("robot", "hand-2"));
  EXPECT_EQ(call.status.error_code(), grpc::StatusCode::PERMISSION_DENIED)
      << call.status.error_message();
  EXPECT_EQ(Status("s1").next_seq(), 0);

  // The server is still up and imports a good file.
  call = Import(Header(Session("s1")), sample_);
  EXPECT_TRUE(call.status.ok()) << call.status.error_message();
  EXPECT_EQ(Status("s1").next_seq(), 5);
}

TEST_F(ImportTest, UnmappedMarkersAreListedOrLeftOutOnRequest) {
  v1::RobotConfig config = SampleConfig();
  config.mutable_markers(3)->clear_mocap_index();
  config.mutable_markers(3)->set_mocap_label("NOPE");
  config.mutable_markers(5)->clear_mocap_index();
  config.mutable_markers(5)->set_mocap_label("ALSO_NOPE");
  CreateRobot("hand-3", config);
  CreateSession("s1", "hand-3");
  const std::string session = "robots/hand-3/sessions/s1";

  v1::ImportMocapRequest header = Header(session);
  ImportCall call = Import(header, sample_);
  EXPECT_EQ(call.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(call.status.error_message(), HasSubstr("NOPE"));
  EXPECT_THAT(call.status.error_message(), HasSubstr("ALSO_NOPE"));  // every one, at once
  EXPECT_EQ(GetUploadStatus(*stub_, calibd_->admin_token(), session).next_seq(), 0);

  header.set_allow_missing_markers(true);
  call = Import(header, sample_);
  ASSERT_TRUE(call.status.ok()) << call.status.error_message();
  EXPECT_EQ(call.response.matches_size(), 23);
  ASSERT_EQ(call.response.missing_markers_size(), 2);
  EXPECT_THAT(call.response.missing_markers(0), HasSubstr(config.markers(3).id()));
}

// --- ImportManualCalibration -------------------------------------------------

v1::ImportManualCalibrationResponse ImportTables(const CalibdProcess& calibd,
                                                 v1::CalibService::Stub& stub,
                                                 const v1::ImportManualCalibrationRequest& request,
                                                 grpc::Status* status) {
  grpc::ClientContext context;
  calibd.Authorize(context);
  v1::ImportManualCalibrationResponse response;
  *status = stub.ImportManualCalibration(&context, request, &response);
  return response;
}

const v1::JointSensor* FindSensor(const v1::RobotConfig& config, const std::string& joint) {
  for (const v1::JointSensor& s : config.sensors()) {
    if (s.joint() == joint) return &s;
  }
  return nullptr;
}

TEST_F(ImportTest, ManualCalibrationFromShadowYamlGoesIntoANewRobot) {
  v1::ImportManualCalibrationRequest request;
  request.set_builtin_model("shadow_hand");
  request.set_content(ReadWholeFile(std::string(kShadowData) + "list_form.yaml"));
  request.set_file_name("list_form.yaml");
  grpc::Status status;
  v1::ImportManualCalibrationResponse r = ImportTables(*calibd_, *stub_, request, &status);
  ASSERT_TRUE(status.ok()) << status.error_message();
  ASSERT_GT(r.imported_size(), 0);
  const v1::JointSensor* sensor = FindSensor(r.config(), r.imported(0));
  ASSERT_NE(sensor, nullptr);
  const v1::RobotConfig builtin = BuiltinConfig();
  const v1::JointSensor* before = FindSensor(builtin, r.imported(0));
  ASSERT_NE(before, nullptr);
  EXPECT_NE(sensor->SerializeAsString(),
            before->SerializeAsString())
      << "the file's table replaced the built-in one";

  // The config goes into CreateRobot as is.
  CreateRobot("jig-hand", r.config());
  grpc::ClientContext context;
  calibd_->Authorize(context);
  v1::GetRobotRequest get;
  get.set_name("robots/jig-hand");
  v1::Robot robot;
  ASSERT_TRUE(stub_->GetRobot(&context, get, &robot).ok());
  const v1::JointSensor* stored = FindSensor(robot.config(), r.imported(0));
  ASSERT_NE(stored, nullptr);
  EXPECT_EQ(stored->SerializeAsString(),
            sensor->SerializeAsString());
}

TEST_F(ImportTest, ManualCalibrationDefectsAreListedOrRepaired) {
  v1::ImportManualCalibrationRequest request;
  request.set_builtin_model("shadow_hand");
  request.set_content(ReadWholeFile(std::string(kShadowData) + "repairable.yaml"));
  request.set_file_name("repairable.yaml");
  grpc::Status status;
  ImportTables(*calibd_, *stub_, request, &status);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  // Every problem at once.
  EXPECT_THAT(status.error_message(), HasSubstr("repairable.yaml: 3 problems; nothing imported"));
  EXPECT_THAT(status.error_message(), HasSubstr("repairable.yaml:5: FFJ2: not monotonic"));
  EXPECT_THAT(status.error_message(), HasSubstr("repairable.yaml:6: MFJ3: not strictly"));
  EXPECT_THAT(status.error_message(), HasSubstr("no sensor for XXJ9 (line 9)"));

  request.set_repair_tables(true);
  request.add_skip_joints("XXJ9");
  v1::ImportManualCalibrationResponse r = ImportTables(*calibd_, *stub_, request, &status);
  ASSERT_TRUE(status.ok()) << status.error_message();
  EXPECT_THAT(r.imported(), ::testing::ElementsAre("FFJ3", "FFJ2", "MFJ3"));
  EXPECT_THAT(r.skipped(), ::testing::ElementsAre("XXJ9"));
  ASSERT_EQ(r.repairs_size(), 2);
  EXPECT_THAT(r.repairs(0), HasSubstr("FFJ2 (line 5): dropped 1 of 5 rows: raw 1162 -> 0 deg"));

  // The request's own fields.
  v1::ImportManualCalibrationRequest no_base;
  no_base.set_content("sr_calibrations: []");
  ImportTables(*calibd_, *stub_, no_base, &status);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(status.error_message(), HasSubstr("base: missing"));
  v1::ImportManualCalibrationRequest bad_model;
  bad_model.set_builtin_model("../etc");
  bad_model.set_content("sr_calibrations: []");
  ImportTables(*calibd_, *stub_, bad_model, &status);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(status.error_message(), HasSubstr("builtin_model"));
  v1::ImportManualCalibrationRequest bad_yaml;
  bad_yaml.set_builtin_model("shadow_hand");
  bad_yaml.set_content("sr_calibrations: [[\"FFJ1\", [[1, 2]");
  ImportTables(*calibd_, *stub_, bad_yaml, &status);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(status.error_message(), HasSubstr("calibration.yaml:"));
}

}  // namespace
}  // namespace calib::testing
