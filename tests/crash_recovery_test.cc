// kill -9 evidence, bounded and seeded: the real calibd on a real SQLite file
// is SIGKILLed at seeded points of an upload and of calibration jobs, then
// restarted on the same file, and the client carries on from what the server
// says it holds (GetUploadStatus.next_seq; jobs re-run by themselves).
//
// What must hold at every kill point: no acknowledged batch is lost; what is
// stored is byte-identical to what was sent, with no duplicates and no gaps;
// an interrupted job finishes with the same export as an uninterrupted run on
// the same sessions. The kill points come from a fixed seed, so a failure
// names a point that can be replayed; where exactly the server is at the
// moment of the signal is not fixed, which is the point: the checks are
// invariants that hold for any interleaving.
#include <google/protobuf/util/json_util.h>
#include <google/protobuf/util/time_util.h>
#include <gtest/gtest.h>
#include <signal.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "formats/batching.h"
#include "formats/csv.h"
#include "tests/calibctl_fixture.h"
#include "tests/calibd_process.h"

namespace calib::testing {
namespace {

constexpr char kRobot[] = "hand";
constexpr char kSession[] = "robots/hand/sessions/tracking";
// Fixed: the kill points of every run are the same.
constexpr uint32_t kSeed = 20240611;

std::string Calibctl() {
  const char* path = std::getenv("CALIBCTL");
  return path ? path : "";
}

// `calibctl simulate` into `out` (tracking session only unless `loops`),
// optionally uploading to `calibd` as robot kRobot, sealed.
void Simulate(const std::string& out, int seed, double duration_s, const std::string& loops,
              const CalibdProcess* calibd) {
  std::vector<std::string> argv = {Calibctl()};
  if (calibd != nullptr) {
    argv.insert(argv.end(), {"--server", "127.0.0.1:" + std::to_string(calibd->port()), "--token",
                             calibd->admin_token()});
  }
  argv.insert(argv.end(), {"simulate", "--out", out, "--seed", std::to_string(seed), "--duration-s",
                           std::to_string(duration_s), "--loop-duration-s", "8", "--loops", loops});
  if (calibd != nullptr) argv.insert(argv.end(), {"--upload", kRobot});
  std::string text;
  ASSERT_EQ(RunCommand(argv, &text), 0) << text;
}

// ---------------------------------------------------------------- upload

// The simulated tracking session as the batches calibctl would send
// (formats/batching.h), `frames_per_batch` mocap frames each.
std::vector<v1::SampleBatch> SimulatedBatches(const std::string& sim_dir,
                                              int64_t frames_per_batch) {
  absl::StatusOr<formats::MocapTable> mocap =
      formats::ReadMocapCsv(sim_dir + "/tracking.mocap.csv", formats::LengthUnit::kMillimetre);
  absl::StatusOr<formats::SensorTable> sensors =
      formats::ReadSensorCsv(sim_dir + "/tracking.sensors.csv");
  EXPECT_TRUE(mocap.ok()) << mocap.status();
  EXPECT_TRUE(sensors.ok()) << sensors.status();
  std::vector<v1::SampleBatch> batches;
  if (!mocap.ok() || !sensors.ok()) return batches;
  formats::SampleBatcher batcher(&*mocap, &*sensors, frames_per_batch);
  for (int64_t seq = 0; seq < batcher.num_batches(); ++seq) batches.push_back(batcher.Batch(seq));
  return batches;
}

// Creates robot kRobot with the simulator's robot.json and its tracking
// session.
void CreateRobotAndSession(const CalibdProcess& calibd, const std::string& sim_dir) {
  auto stub = calibd.Stub();
  v1::CreateRobotRequest robot;
  robot.set_robot_id(kRobot);
  robot.mutable_robot()->set_builtin_model("shadow_hand");
  const std::string json = ReadWholeFile(sim_dir + "/robot.json");
  ASSERT_TRUE(
      google::protobuf::util::JsonStringToMessage(json, robot.mutable_robot()->mutable_config())
          .ok());
  grpc::ClientContext c1;
  calibd.Authorize(c1);
  v1::Robot created;
  grpc::Status s = stub->CreateRobot(&c1, robot, &created);
  ASSERT_TRUE(s.ok()) << s.error_message();
  v1::CreateSessionRequest session;
  session.set_parent(std::string("robots/") + kRobot);
  session.set_session_id("tracking");
  session.mutable_session()->set_kind(v1::Session::TRACKING);
  grpc::ClientContext c2;
  calibd.Authorize(c2);
  v1::Session out;
  s = stub->CreateSession(&c2, session, &out);
  ASSERT_TRUE(s.ok()) << s.error_message();
}

v1::UploadStatus Status(const CalibdProcess& calibd) {
  return GetUploadStatus(*calibd.Stub(), calibd.admin_token(), kSession);
}

std::vector<v1::SampleBatch> ReadBack(const CalibdProcess& calibd) {
  return ReadAllBatches(*calibd.Stub(), calibd.admin_token(), kSession);
}

// The session holds exactly batches [0, stored.size()) of `sent`, byte for
// byte and in order: a duplicate or a gap would shift or break the match.
void ExpectStoredPrefix(const std::vector<v1::SampleBatch>& stored,
                        const std::vector<v1::SampleBatch>& sent, const std::string& when) {
  ASSERT_LE(stored.size(), sent.size()) << when;
  for (size_t i = 0; i < stored.size(); ++i) {
    ASSERT_EQ(stored[i].seq(), static_cast<int64_t>(i)) << when;
    ASSERT_EQ(stored[i].SerializeAsString(), sent[i].SerializeAsString())
        << when << ": batch " << i << " differs from what was sent";
  }
}

// Where the server dies: when the ack of `seq` arrives, or right after the
// client has written `seq` (the batch and those before it possibly still in
// flight, committed or not).
struct KillPoint {
  int64_t seq = 0;
  bool on_ack = true;
};

// One kill point in each of `count` equal slots of the first count/(count+1)
// of the session, at a seeded seq within its slot, with a seeded mode. The
// slots keep the points apart and the last well before the final batch, so
// every stream is cut before it completes even when the server committed a
// window of batches beyond the last ack.
std::vector<KillPoint> SeededKillPoints(int count, int64_t batches, uint32_t seed) {
  std::mt19937 rng(seed);
  const int64_t slot = batches / (count + 1);
  std::uniform_int_distribution<int64_t> offset(0, slot - 1);
  std::bernoulli_distribution on_ack(0.5);
  std::vector<KillPoint> points;
  for (int i = 0; i < count; ++i) {
    const int64_t seq = i * slot + offset(rng);
    points.push_back({.seq = seq, .on_ack = on_ack(rng)});
  }
  return points;
}

struct StreamOutcome {
  // The seq the next ack would have carried (`first` when none came).
  int64_t next_ack = 0;
  grpc::Status status;
};

// Streams sent[first..] to the session; SIGKILLs the server at `kill` (when
// given). Acks must come in order from `first`.
StreamOutcome StreamFrom(CalibdProcess& calibd, const std::vector<v1::SampleBatch>& sent,
                         int64_t first, const KillPoint* kill) {
  auto stub = calibd.Stub();
  grpc::ClientContext context;
  calibd.Authorize(context);
  auto stream = stub->UploadSamples(&context);
  const pid_t pid = calibd.pid();
  std::thread writer([&] {
    for (int64_t seq = first; seq < static_cast<int64_t>(sent.size()); ++seq) {
      v1::UploadSamplesRequest request;
      if (seq == first) request.set_session(kSession);
      *request.mutable_batch() = sent[seq];
      if (!stream->Write(request)) return;
      // Only the signal here; the main thread reaps the process.
      if (kill != nullptr && !kill->on_ack && seq == kill->seq) ::kill(pid, SIGKILL);
    }
    stream->WritesDone();
  });
  StreamOutcome out;
  out.next_ack = first;
  v1::UploadSamplesResponse ack;
  while (stream->Read(&ack)) {
    EXPECT_EQ(ack.seq(), out.next_ack) << "acks out of order";
    EXPECT_FALSE(ack.duplicate()) << "seq " << ack.seq()
                                  << " was sent once per stream from next_seq";
    out.next_ack = ack.seq() + 1;
    if (kill != nullptr && kill->on_ack && ack.seq() >= kill->seq) calibd.Kill();
  }
  writer.join();
  out.status = stream->Finish();
  if (kill != nullptr) calibd.Kill();  // reaps it (the writer only signalled)
  return out;
}

TEST(CrashRecoveryTest, UploadSurvivesTenKillsAtSeededPoints) {
  ASSERT_FALSE(Calibctl().empty()) << "CALIBCTL not set: run through ctest";
  const std::string dir = TempDir("crash-upload");
  // 24 s of tracking in 120-frame batches: 96 batches of about 65 KB.
  Simulate(dir + "/sim", 31, 24, "none", nullptr);
  const std::vector<v1::SampleBatch> sent = SimulatedBatches(dir + "/sim", 120);
  ASSERT_EQ(sent.size(), 96u);
  const int64_t total = static_cast<int64_t>(sent.size());

  CalibdProcess calibd = CalibdProcess::StartOrDie(dir);
  CreateRobotAndSession(calibd, dir + "/sim");
  // Batches the client knows are durable: acknowledged, or reported by an
  // earlier next_seq. Neither may be taken back by a later kill.
  int64_t durable = 0;
  int64_t next = 0;
  std::printf("kill at seq  mode   durable  next_seq after restart\n");
  for (KillPoint kill : SeededKillPoints(10, total, kSeed)) {
    // A point the server already passed (committed, not acknowledged, before
    // the last kill) moves to the first batch of this stream.
    kill.seq = std::max(kill.seq, next);
    ASSERT_LT(kill.seq, total - 1);
    const StreamOutcome cut = StreamFrom(calibd, sent, next, &kill);
    EXPECT_FALSE(cut.status.ok()) << "the stream outlived the kill at seq " << kill.seq;
    durable = std::max(durable, cut.next_ack);
    calibd = CalibdProcess::StartOrDie(dir);
    next = Status(calibd).next_seq();
    std::printf("%11lld  %-5s  %7lld  %lld\n", static_cast<long long>(kill.seq),
                kill.on_ack ? "ack" : "write", static_cast<long long>(durable),
                static_cast<long long>(next));
    ASSERT_GE(next, durable) << "an acknowledged batch was lost (kill at seq " << kill.seq << ")";
    const std::vector<v1::SampleBatch> stored = ReadBack(calibd);
    ASSERT_EQ(static_cast<int64_t>(stored.size()), next);
    ExpectStoredPrefix(stored, sent, "after the kill at seq " + std::to_string(kill.seq));
    if (::testing::Test::HasFatalFailure()) return;
  }

  // The rest goes in without a kill.
  const StreamOutcome last = StreamFrom(calibd, sent, next, nullptr);
  ASSERT_TRUE(last.status.ok()) << last.status.error_message();
  ASSERT_EQ(last.next_ack, total);
  const v1::UploadStatus status = Status(calibd);
  EXPECT_EQ(status.next_seq(), total);
  int64_t frames = 0, samples = 0;
  for (const v1::SampleBatch& b : sent) {
    frames += b.mocap().timestamps_s_size();
    samples += b.sensors().timestamps_s_size();
  }
  EXPECT_EQ(status.mocap_frames(), frames);
  EXPECT_EQ(status.sensor_samples(), samples);
  const std::vector<v1::SampleBatch> stored = ReadBack(calibd);
  ASSERT_EQ(stored.size(), sent.size()) << "duplicates or gaps";
  ExpectStoredPrefix(stored, sent, "at the end");
}

// ---------------------------------------------------------------- jobs

// A running job's stages are STAGE_LOADING .. STAGE_VALIDATION, in enum order.
bool IsRunningStage(v1::CalibrationStage stage) {
  return stage >= v1::STAGE_LOADING && stage <= v1::STAGE_VALIDATION;
}

v1::Calibration CreateJob(const CalibdProcess& calibd, const std::string& id) {
  auto stub = calibd.Stub();
  grpc::ClientContext context;
  calibd.Authorize(context);
  v1::CreateCalibrationRequest request;
  request.set_parent(std::string("robots/") + kRobot);
  request.set_calibration_id(id);
  for (const char* s : {"tracking", "loop-th-ff"}) {
    request.mutable_calibration()->add_sessions(std::string("robots/") + kRobot + "/sessions/" + s);
  }
  v1::Calibration out;
  const grpc::Status s = stub->CreateCalibration(&context, request, &out);
  EXPECT_TRUE(s.ok()) << s.error_message();
  return out;
}

// Watches `name` until it is terminal or, with `stage`, RUNNING at `stage`
// or a later one (a stage shorter than one watch message is not missed);
// returns the last message.
v1::Calibration WatchUntil(const CalibdProcess& calibd, const std::string& name,
                           v1::CalibrationStage stage = v1::CALIBRATION_STAGE_UNSPECIFIED) {
  auto stub = calibd.Stub();
  grpc::ClientContext context;
  calibd.Authorize(context);
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::minutes(5));
  v1::WatchCalibrationRequest request;
  request.set_name(name);
  auto reader = stub->WatchCalibration(&context, request);
  v1::Calibration c, last;
  while (reader->Read(&c)) {
    last = c;
    if (stage != v1::CALIBRATION_STAGE_UNSPECIFIED && c.state() == v1::Calibration::RUNNING &&
        c.current_stage() >= stage && IsRunningStage(c.current_stage())) {
      context.TryCancel();
      break;
    }
  }
  reader->Finish();
  return last;
}

// The JSON export without what names the run (its id and finish time).
nlohmann::json ExportWithoutRunIdentity(const CalibdProcess& calibd, const std::string& name) {
  auto stub = calibd.Stub();
  grpc::ClientContext context;
  calibd.Authorize(context);
  v1::ExportCalibrationRequest request;
  request.set_name(name);
  request.set_format(v1::ExportCalibrationRequest::JSON);
  v1::ExportCalibrationResponse response;
  const grpc::Status s = stub->ExportCalibration(&context, request, &response);
  EXPECT_TRUE(s.ok()) << s.error_message();
  if (!s.ok()) return nullptr;
  nlohmann::json j = nlohmann::json::parse(response.content());
  j["calibration"].erase("name");
  j.erase("created");
  return j;
}

// Two jobs on the same short sessions, each SIGKILLed at seeded stages (at
// most twice: a job interrupted too often is failed on purpose), finish as
// an uninterrupted job does: SUCCEEDED, one more attempt per kill, and an
// equal export.
TEST(CrashRecoveryTest, JobsSurviveKillsAtSeededStages) {
  ASSERT_FALSE(Calibctl().empty()) << "CALIBCTL not set: run through ctest";
  const std::string dir = TempDir("crash-job");
  // One core: one job at a time, and the run is the same run every time.
  const std::vector<std::string> flags = {"--cores", "1"};
  CalibdProcess calibd = CalibdProcess::StartOrDie(dir, flags);
  Simulate(dir + "/sim", 37, 12, "th-ff", &calibd);

  const std::string reference = CreateJob(calibd, "reference").name();
  const v1::Calibration done = WatchUntil(calibd, reference);
  ASSERT_EQ(done.state(), v1::Calibration::SUCCEEDED) << done.error_message();
  std::printf("uninterrupted job: %.1f s\n",
              google::protobuf::util::TimeUtil::DurationToMilliseconds(done.finish_time() -
                                                                       done.start_time()) /
                  1e3);
  const nlohmann::json expected = ExportWithoutRunIdentity(calibd, reference);
  ASSERT_FALSE(expected.is_null());

  // Seeded stages to kill at: two (in order) for the first job, one for the
  // second. "validation" is left out: it can end before a watch sees it.
  std::mt19937 rng(kSeed);
  std::uniform_int_distribution<int> stage(v1::STAGE_LOADING, v1::STAGE_LOOP_CLOSURE);
  std::vector<std::vector<v1::CalibrationStage>> plans(2);
  int a = stage(rng), b = stage(rng);
  plans[0] = {static_cast<v1::CalibrationStage>(std::min(a, b)),
              static_cast<v1::CalibrationStage>(std::max(a, b))};
  plans[1] = {static_cast<v1::CalibrationStage>(stage(rng))};

  for (size_t j = 0; j < plans.size(); ++j) {
    const std::string name = CreateJob(calibd, "job-" + std::to_string(j)).name();
    for (const v1::CalibrationStage at : plans[j]) {
      const v1::Calibration seen = WatchUntil(calibd, name, at);
      ASSERT_EQ(seen.state(), v1::Calibration::RUNNING)
          << name << " ended before stage " << v1::CalibrationStage_Name(at) << ": "
          << seen.error_message();
      std::printf("%s: kill -9 at stage %s (target %s), attempt %d\n", name.c_str(),
                  v1::CalibrationStage_Name(seen.current_stage()).c_str(),
                  v1::CalibrationStage_Name(at).c_str(), seen.attempts());
      calibd.Kill();
      calibd = CalibdProcess::StartOrDie(dir, flags);
    }
    const v1::Calibration finished = WatchUntil(calibd, name);
    ASSERT_EQ(finished.state(), v1::Calibration::SUCCEEDED) << finished.error_message();
    EXPECT_EQ(finished.attempts(), static_cast<int>(plans[j].size()) + 1);
    // As a JSON patch from the uninterrupted run's export (empty: equal).
    const nlohmann::json diff =
        nlohmann::json::diff(expected, ExportWithoutRunIdentity(calibd, name));
    EXPECT_TRUE(diff.empty()) << name << "'s export differs from the uninterrupted run's: "
                              << diff.dump().substr(0, 2000);
  }
}

}  // namespace
}  // namespace calib::testing
