// Ingest benchmark: end-to-end upload (client -> calibd -> durable commit)
// for one robot and for several robots at once, beside the raw SQLite floor
// (the same bytes inserted directly as chunked BLOBs, WAL, synchronous=FULL),
// in one run on one machine so the ratios are comparable.
//
//   build/bench/ingest_bench [--minutes 10] [--robots 4] [--batch-frames 1024]
//
// Workload (defaults): a 10-minute session, 480 Hz mocap with the built-in
// hand's 25 markers, 1 kHz sensor samples for its 24 joints, batches of 1024
// mocap frames with the sensor samples of the same time span.
#include <sqlite3.h>
#include <sys/wait.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <thread>

#include "tests/calibd_process.h"
#include "tests/test_data.h"

namespace calib::bench {
namespace {

using Clock = std::chrono::steady_clock;

struct Args {
  double minutes = 10;
  int robots = 4;
  int batch_frames = 1024;
};

double Seconds(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}

std::vector<v1::SampleBatch> MakeSession(const v1::RobotConfig& config, const Args& args) {
  const int64_t frames = static_cast<int64_t>(args.minutes * 60 * 480);
  const int64_t batches = (frames + args.batch_frames - 1) / args.batch_frames;
  const int sensor_per_batch =
      static_cast<int>(args.batch_frames * 1000 / 480 + 1);  // same time span
  std::vector<v1::SampleBatch> session;
  for (int64_t i = 0; i < batches; ++i) {
    session.push_back(testing::MakeBatch(
        config, {.seq = i, .mocap_frames = args.batch_frames, .sensor_samples = sensor_per_batch}));
  }
  return session;
}

// The floor: each batch's serialized bytes as one BLOB row, one durable
// commit per batch, straight into SQLite.
double RawSqliteSeconds(const std::string& path, const std::vector<std::string>& payloads) {
  sqlite3* db = nullptr;
  sqlite3_open(path.c_str(), &db);
  sqlite3_exec(db, "PRAGMA journal_mode=WAL; PRAGMA synchronous=FULL;"
               "CREATE TABLE chunks(session INTEGER, seq INTEGER, payload BLOB,"
               " PRIMARY KEY(session, seq));",
               nullptr, nullptr, nullptr);
  sqlite3_stmt* insert = nullptr;
  sqlite3_prepare_v2(db, "INSERT INTO chunks VALUES(1, ?, ?)", -1, &insert, nullptr);
  auto start = Clock::now();
  for (size_t i = 0; i < payloads.size(); ++i) {
    sqlite3_exec(db, "BEGIN", nullptr, nullptr, nullptr);
    sqlite3_bind_int64(insert, 1, static_cast<int64_t>(i));
    sqlite3_bind_blob(insert, 2, payloads[i].data(), static_cast<int>(payloads[i].size()),
                      SQLITE_STATIC);
    sqlite3_step(insert);
    sqlite3_reset(insert);
    sqlite3_exec(db, "COMMIT", nullptr, nullptr, nullptr);
  }
  double seconds = Seconds(start);
  sqlite3_finalize(insert);
  sqlite3_close(db);
  return seconds;
}

void CreateRobotAndSession(const testing::CalibdProcess& calibd, const std::string& robot_id) {
  auto stub = calibd.Stub();
  grpc::ClientContext c1;
  calibd.Authorize(c1);
  v1::CreateRobotRequest robot;
  robot.set_robot_id(robot_id);
  robot.mutable_robot()->set_builtin_model("shadow_hand");
  v1::Robot out;
  grpc::Status s = stub->CreateRobot(&c1, robot, &out);
  if (!s.ok()) {
    std::fprintf(stderr, "CreateRobot: %s\n", s.error_message().c_str());
    std::exit(1);
  }
  grpc::ClientContext c2;
  calibd.Authorize(c2);
  v1::CreateSessionRequest session;
  session.set_parent("robots/" + robot_id);
  session.set_session_id("s1");
  session.mutable_session()->set_kind(v1::Session::TRACKING);
  v1::Session session_out;
  stub->CreateSession(&c2, session, &session_out);
}

// Uploads the session to `robots` robots at once; returns wall seconds.
double EndToEndSeconds(const testing::CalibdProcess& calibd,
                       const std::vector<v1::SampleBatch>& session, int robots,
                       const std::string& prefix) {
  for (int r = 0; r < robots; ++r) CreateRobotAndSession(calibd, prefix + std::to_string(r));
  std::vector<std::thread> uploaders;
  std::vector<grpc::Status> statuses(robots);
  auto start = Clock::now();
  for (int r = 0; r < robots; ++r) {
    uploaders.emplace_back([&, r] {
      auto stub = calibd.Stub();
      testing::UploadOutcome outcome = testing::UploadBatches(
          *stub, calibd.admin_token(), "robots/" + prefix + std::to_string(r) + "/sessions/s1",
          session);
      statuses[r] = outcome.status;
      if (outcome.acks.size() != session.size()) statuses[r] = grpc::Status::CANCELLED;
    });
  }
  for (auto& t : uploaders) t.join();
  double seconds = Seconds(start);
  for (const auto& s : statuses) {
    if (!s.ok()) {
      std::fprintf(stderr, "upload failed: %s\n", s.error_message().c_str());
      std::exit(1);
    }
  }
  return seconds;
}

int64_t PeakRssKb(pid_t pid) {
  std::ifstream status("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(status, line)) {
    if (line.rfind("VmHWM:", 0) == 0) return std::atoll(line.c_str() + 6);
  }
  return -1;
}

int Main(const Args& args) {
  const v1::RobotConfig config = testing::BuiltinConfig();
  std::vector<v1::SampleBatch> session = MakeSession(config, args);
  std::vector<std::string> payloads;
  int64_t bytes = 0, frames = 0, samples = 0;
  for (const auto& b : session) {
    payloads.push_back(b.SerializeAsString());
    bytes += static_cast<int64_t>(payloads.back().size());
    frames += b.mocap().timestamps_s_size();
    samples += b.sensors().timestamps_s_size();
  }
  const double session_s = args.minutes * 60;
  std::printf("workload: %.1f min session, %lld mocap frames x %d markers (480 Hz), %lld sensor "
              "samples x %d joints (1 kHz), %zu batches of %d frames, %.1f MB serialized\n",
              args.minutes, static_cast<long long>(frames), config.markers_size(),
              static_cast<long long>(samples), config.sensors_size(), session.size(),
              args.batch_frames, bytes / 1e6);

  const std::string dir = std::filesystem::temp_directory_path() / "calib_ingest_bench";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir + "/server");

  const double raw_s = RawSqliteSeconds(dir + "/raw.db", payloads);
  std::printf("raw SQLite floor (1 commit per batch, WAL, FULL): %.2f s  %.0f frames/s  %.1f MB/s"
              "  %.0fx real time\n",
              raw_s, frames / raw_s, bytes / 1e6 / raw_s, session_s / raw_s);

  testing::CalibdProcess calibd = testing::CalibdProcess::StartOrDie(dir + "/server");
  const double one_s = EndToEndSeconds(calibd, session, 1, "solo-");
  std::printf("end to end, 1 robot:  %.2f s  %.0f frames/s  %.1f MB/s  %.0fx real time  "
              "= %.0f%% of the raw floor\n",
              one_s, frames / one_s, bytes / 1e6 / one_s, session_s / one_s,
              100 * raw_s / one_s);
  const double many_s = EndToEndSeconds(calibd, session, args.robots, "fleet-");
  std::printf("end to end, %d robots at once: %.2f s  %.0f frames/s in all  %.0fx real time per "
              "robot\n",
              args.robots, many_s, args.robots * frames / many_s, session_s / many_s);
  std::printf("peak calibd memory (VmHWM): %.1f MB\n", PeakRssKb(calibd.pid()) / 1024.0);
  calibd.Terminate();
  std::filesystem::remove_all(dir);
  return 0;
}

}  // namespace
}  // namespace calib::bench

int main(int argc, char** argv) {
  // Default to the calibd built beside this binary: build/bench/ -> build/server/.
  if (std::getenv("CALIBD") == nullptr) {
    std::filesystem::path self = std::filesystem::canonical("/proc/self/exe");
    setenv("CALIBD", (self.parent_path().parent_path() / "server" / "calibd").c_str(), 0);
  }
  calib::bench::Args args;
  for (int i = 1; i + 1 < argc; i += 2) {
    if (!std::strcmp(argv[i], "--minutes")) args.minutes = std::atof(argv[i + 1]);
    if (!std::strcmp(argv[i], "--robots")) args.robots = std::atoi(argv[i + 1]);
    if (!std::strcmp(argv[i], "--batch-frames")) args.batch_frames = std::atoi(argv[i + 1]);
  }
  return calib::bench::Main(args);
}
