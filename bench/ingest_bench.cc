// Ingest benchmark: end-to-end upload (client -> calibd -> durable commit)
// for one robot and for a fleet of robots streaming at once, beside two floors
// measured in the same run on the same machine so the ratios are comparable:
// the raw SQLite floor (the same bytes inserted directly as BLOBs, one commit
// per batch, WAL, synchronous=FULL) and a single robot's end-to-end rate.
//
//   build/bench/ingest_bench [--robots 100] [--seconds 20] [--batch-frames 1024]
//   build/bench/ingest_bench --robots 4 --minutes 10     # long sessions
//   build/bench/ingest_bench --probe-port PORT --seconds 10  # health only, own process
//   build/bench/ingest_bench --calibd-flag --max-inflight-mb=64  # calibd flags
//   build/bench/ingest_bench --fleet-nice 10   # the simulated robots' threads niced
//
// The simulated robots run on calibd's own machine (2 cores here), where
// their client threads (building, serializing and sending batches) take CPU
// that real robots, on their own computers, never take from the server.
// --fleet-nice N runs those threads N nice levels lower, so that calibd's
// threads (and the probers, which stay at the bench's priority) win the
// cores when they compete: closer to a real lab's deployment. The default 0
// is the harsher setting, clients and server at one priority.
//
// Workload (defaults): 100 robots, each with its own robot token, its own
// channel (TCP connection) and its own session of 20 s: 480 Hz mocap with the
// built-in hand's 25 markers and 1 kHz sensor samples for its 24 joints, in
// batches of 1024 mocap frames with the sensor samples of the same time span.
// All robots start together and upload as fast as calibd acks. A prober
// calls grpc.health.v1.Health/Check every 10 ms on its own channel during the
// fleet ingest, and a second one from a child process of its own, whose
// latency the robots' client threads and their gRPC work cannot delay. The fleet runs on a fresh calibd so its peak RSS
// (VmHWM) is the fleet's alone.
//
// Figures: per-robot throughput as a multiple of real time (session seconds /
// upload wall seconds; min, median, max), health latency p50/p99/max, calibd's
// peak RSS, and every robot whose upload failed with its status. Nothing is
// asserted: a failure is reported, never fatal.
#include <spawn.h>
#include <sqlite3.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <thread>

#include "absl/strings/str_cat.h"
#include "grpc_health/v1/health.grpc.pb.h"
#include "tests/calibd_process.h"
#include "tests/test_data.h"

namespace calib::bench {
namespace {

using Clock = std::chrono::steady_clock;

// calibd's writer coalesces up to this many writes per commit
// (storage::Options::max_coalesced_writes).
constexpr int kWriterBatchesPerCommit = 64;
// The page size calibd creates its databases with (storage/database.cc).
constexpr int kCalibdPageSizeBytes = 16384;

struct Args {
  double session_s = 20;
  int robots = 100;
  int batch_frames = 1024;
  int probe_port = 0;  // set: only probe that calibd's health (ProbeOnly)
  std::vector<std::string> calibd_flags;  // --calibd-flag F: passed to both calibds
  int fleet_nice = 0;  // --fleet-nice N: the uploader threads' nice increment (0..19)
};

double Seconds(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}

std::vector<v1::SampleBatch> MakeSession(const v1::RobotConfig& config, const Args& args) {
  const int64_t frames = static_cast<int64_t>(args.session_s * 480);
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

// The floors: each batch's serialized bytes as one BLOB row, straight into
// SQLite (WAL, synchronous=FULL), for `robots` sessions one after another,
// committing every `batches_per_commit` batches. One robot with one commit
// per batch is the single-stream floor; the whole fleet's bytes with the
// commits coalesced as calibd's writer does (64 batches) is the storage
// bound of the fleet ingest, since calibd has one writer.
double RawSqliteSeconds(const std::string& path, const std::vector<std::string>& payloads,
                        int robots, int batches_per_commit, int page_size_bytes) {
  sqlite3* db = nullptr;
  sqlite3_open(path.c_str(), &db);
  sqlite3_exec(db, absl::StrCat("PRAGMA page_size = ", page_size_bytes).c_str(), nullptr, nullptr,
               nullptr);
  sqlite3_exec(db, "PRAGMA journal_mode=WAL; PRAGMA synchronous=FULL;"
               "CREATE TABLE chunks(session INTEGER, seq INTEGER, payload BLOB,"
               " PRIMARY KEY(session, seq));",
               nullptr, nullptr, nullptr);
  sqlite3_stmt* insert = nullptr;
  // The cache calibd's writer has (payload of a transaction + 16 MB).
  sqlite3_exec(db, absl::StrCat("PRAGMA cache_size = -", ((64 << 20) + (16 << 20)) >> 10).c_str(),
               nullptr, nullptr, nullptr);
  sqlite3_prepare_v2(db, "INSERT INTO chunks VALUES(?, ?, ?)", -1, &insert, nullptr);
  auto start = Clock::now();
  int in_transaction = 0;
  for (int r = 0; r < robots; ++r) {
    for (size_t i = 0; i < payloads.size(); ++i) {
      if (in_transaction == 0) sqlite3_exec(db, "BEGIN", nullptr, nullptr, nullptr);
      sqlite3_bind_int64(insert, 1, r);
      sqlite3_bind_int64(insert, 2, static_cast<int64_t>(i));
      sqlite3_bind_blob(insert, 3, payloads[i].data(), static_cast<int>(payloads[i].size()),
                        SQLITE_STATIC);
      sqlite3_step(insert);
      sqlite3_reset(insert);
      if (++in_transaction == batches_per_commit) {
        sqlite3_exec(db, "COMMIT", nullptr, nullptr, nullptr);
        in_transaction = 0;
      }
    }
  }
  if (in_transaction > 0) sqlite3_exec(db, "COMMIT", nullptr, nullptr, nullptr);
  double seconds = Seconds(start);
  sqlite3_finalize(insert);
  sqlite3_close(db);
  return seconds;
}

// A channel of its own (its own TCP connection), as a separate robot has.
std::shared_ptr<grpc::Channel> OwnChannel(const testing::CalibdProcess& calibd, int index) {
  grpc::ChannelArguments args;
  args.SetInt("calib.bench.channel", index);  // distinct args: no shared subchannel
  args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
  return grpc::CreateCustomChannel(absl::StrCat("127.0.0.1:", calibd.port()),
                                   grpc::InsecureChannelCredentials(), args);
}

struct Robot {
  std::string id;
  std::string token;  // a robot token bound to this robot
  std::string session;
  // Outcome of the upload.
  double wall_s = 0;
  size_t acked = 0;
  grpc::Status status;
  std::string setup_error;
};

// Creates the robot (admin token), its robot token and, with that token, its
// session. Failures are recorded in robot.setup_error.
void SetUpRobot(const testing::CalibdProcess& calibd, Robot& robot) {
  auto stub = calibd.Stub();
  grpc::ClientContext c1;
  calibd.Authorize(c1);
  v1::CreateRobotRequest create;
  create.set_robot_id(robot.id);
  create.mutable_robot()->set_builtin_model("shadow_hand");
  v1::Robot out;
  if (grpc::Status s = stub->CreateRobot(&c1, create, &out); !s.ok()) {
    robot.setup_error = "CreateRobot: " + s.error_message();
    return;
  }
  robot.token = calibd.CreateToken("robot", robot.id);
  grpc::ClientContext c2;
  testing::CalibdProcess::AuthorizeWith(c2, robot.token);
  v1::CreateSessionRequest session;
  session.set_parent("robots/" + robot.id);
  session.set_session_id("s1");
  session.mutable_session()->set_kind(v1::Session::TRACKING);
  v1::Session session_out;
  if (grpc::Status s = stub->CreateSession(&c2, session, &session_out); !s.ok()) {
    robot.setup_error = "CreateSession: " + s.error_message();
    return;
  }
  robot.session = "robots/" + robot.id + "/sessions/s1";
}

// Uploads `session` for every robot at once, each on its own channel.
// Each uploader thread first lowers its own priority by `nice` (Linux
// setpriority on a thread id; threads it starts inherit it).
void UploadAll(const testing::CalibdProcess& calibd, const std::vector<v1::SampleBatch>& session,
               std::vector<Robot>& robots, int nice = 0) {
  std::vector<std::thread> uploaders;
  for (size_t r = 0; r < robots.size(); ++r) {
    if (!robots[r].setup_error.empty()) continue;
    uploaders.emplace_back([&, r] {
      if (nice > 0) {
        setpriority(PRIO_PROCESS, static_cast<id_t>(syscall(SYS_gettid)),
                    getpriority(PRIO_PROCESS, 0) + nice);
      }
      Robot& robot = robots[r];
      auto stub = v1::CalibService::NewStub(OwnChannel(calibd, static_cast<int>(r)));
      const auto start = Clock::now();
      testing::UploadOutcome outcome =
          testing::UploadBatches(*stub, robot.token, robot.session, session);
      robot.wall_s = Seconds(start);
      robot.acked = outcome.acks.size();
      robot.status = outcome.status;
    });
  }
  for (auto& t : uploaders) t.join();
}

// Health/Check latencies every `period` on a channel of its own, until `stop`.
struct HealthProbe {
  std::vector<double> latencies_ms;
  std::vector<double> slow_at_s;  // when each check slower than 50 ms started
  int failures = 0;
  std::string first_failure;
};

// `channel` is already connected: its set-up is not the latency measured.
HealthProbe ProbeHealth(const std::shared_ptr<grpc::Channel>& channel,
                        const std::atomic<bool>& stop) {
  HealthProbe probe;
  auto health = grpc::health::v1::Health::NewStub(channel);
  const auto probe_start = Clock::now();
  while (!stop.load()) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(2));
    grpc::health::v1::HealthCheckRequest request;
    grpc::health::v1::HealthCheckResponse response;
    const auto start = Clock::now();
    grpc::Status s = health->Check(&context, request, &response);
    const double ms = Seconds(start) * 1e3;
    if (s.ok() && response.status() == grpc::health::v1::HealthCheckResponse::SERVING) {
      probe.latencies_ms.push_back(ms);
      if (ms > 50) probe.slow_at_s.push_back(std::chrono::duration<double>(start - probe_start).count());
    } else {
      if (probe.failures++ == 0) {
        probe.first_failure = s.ok() ? "status " + std::to_string(response.status())
                                     : absl::StrCat(s.error_code(), ": ", s.error_message());
      }
    }
    // A fixed sampling period; pacing the prober, not synchronising anything.
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return probe;
}

double Percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(p * v.size()))];
}

// CPU seconds (user + system) a process has used, from /proc/PID/stat.
double ProcessCpuSeconds(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/stat");
  std::string stat((std::istreambuf_iterator<char>(in)), {});
  // Fields after the command name (which may hold spaces) start after ')'.
  std::istringstream rest(stat.substr(stat.rfind(')') + 2));
  std::string field;
  double utime = 0, stime = 0;
  for (int i = 3; i <= 15 && rest >> field; ++i) {
    if (i == 14) utime = std::stod(field);
    if (i == 15) stime = std::stod(field);
  }
  return (utime + stime) / static_cast<double>(sysconf(_SC_CLK_TCK));
}

// Busy and total CPU seconds of the whole machine so far, from /proc/stat.
struct MachineCpu {
  double busy_s = 0;
  double total_s = 0;
};
MachineCpu ReadMachineCpu() {
  std::ifstream in("/proc/stat");
  std::string cpu;
  double user = 0, nice = 0, system = 0, idle = 0, iowait = 0, irq = 0, softirq = 0, steal = 0;
  in >> cpu >> user >> nice >> system >> idle >> iowait >> irq >> softirq >> steal;
  const double tick = static_cast<double>(sysconf(_SC_CLK_TCK));
  const double busy = user + nice + system + irq + softirq + steal;
  return {.busy_s = busy / tick, .total_s = (busy + idle + iowait) / tick};
}

int64_t ProcStatusKb(pid_t pid, const char* key) {
  std::ifstream status("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(status, line)) {
    if (line.rfind(key, 0) == 0) return std::atoll(line.c_str() + std::strlen(key));
  }
  return -1;
}

void PrintFleet(const std::vector<Robot>& robots, double session_s, double fleet_wall_s,
                int64_t bytes_per_robot) {
  std::vector<double> multiples;
  std::map<std::string, int> failures;  // "code: message" -> robots
  for (const Robot& robot : robots) {
    std::string error = robot.setup_error;
    if (error.empty() && !robot.status.ok()) {
      error = absl::StrCat("UploadSamples: code ", robot.status.error_code(), ": ",
                           robot.status.error_message());
    }
    if (error.empty()) {
      multiples.push_back(session_s / robot.wall_s);
      continue;
    }
    ++failures[error];
    std::printf("  robot %s FAILED after %zu acked batches, %.2f s: %s\n", robot.id.c_str(),
                robot.acked, robot.wall_s, error.c_str());
  }
  std::printf("fleet: %zu robots at once, %.2f s wall, %.1f MB/s in all; %zu ok, %zu failed\n",
              robots.size(), fleet_wall_s,
              static_cast<double>(multiples.size()) * bytes_per_robot / 1e6 / fleet_wall_s,
              multiples.size(), robots.size() - multiples.size());
  for (const auto& [error, count] : failures) {
    std::printf("  %d robots: %s\n", count, error.c_str());
  }
  if (!multiples.empty()) {
    const int below = static_cast<int>(
        std::count_if(multiples.begin(), multiples.end(), [](double x) { return x < 10; }));
    std::printf("per-robot throughput (x real time): min %.1fx  median %.1fx  max %.1fx  "
                "(%d of %zu below 10x)\n",
                Percentile(multiples, 0), Percentile(multiples, 0.5), Percentile(multiples, 1),
                below, multiples.size());
  }
}

// --probe-port: only probe the health of a calibd already running, from
// this process, which has no upload of its own: tells latency added by
// calibd from latency the fleet's client threads add to a prober sharing
// their process (and its gRPC pollers). Prints "ready" once connected, then
// probes for `seconds`, or until stdin closes when `seconds` is 0 (how Main
// runs it beside the fleet), and prints one line of figures.
int ProbeOnly(int port, double seconds) {
  auto channel = grpc::CreateChannel(absl::StrCat("127.0.0.1:", port),
                                     grpc::InsecureChannelCredentials());
  if (!channel->WaitForConnected(std::chrono::system_clock::now() + std::chrono::seconds(10))) {
    std::printf("cannot connect to 127.0.0.1:%d\n", port);
    return 1;
  }
  std::printf("ready\n");
  std::fflush(stdout);
  std::atomic<bool> stop{false};
  HealthProbe probe;
  std::thread prober([&] { probe = ProbeHealth(channel, stop); });
  if (seconds > 0) {
    std::this_thread::sleep_for(std::chrono::duration<double>(seconds));
  } else {
    char c;
    while (::read(0, &c, 1) > 0) {
    }
  }
  stop = true;
  prober.join();
  std::printf("%zu checks ok, %d failed; latency p50 %.1f ms  p99 %.1f ms  max %.1f ms; %zu "
              "slower than 50 ms\n",
              probe.latencies_ms.size(), probe.failures, Percentile(probe.latencies_ms, 0.5),
              Percentile(probe.latencies_ms, 0.99), Percentile(probe.latencies_ms, 1),
              probe.slow_at_s.size());
  return 0;
}

// ProbeOnly in a child process (this binary), probing until Stop().
class SeparateProber {
 public:
  explicit SeparateProber(int port) {
    int to_child[2], from_child[2];
    if (::pipe(to_child) != 0 || ::pipe(from_child) != 0) return;
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_adddup2(&actions, to_child[0], 0);
    posix_spawn_file_actions_adddup2(&actions, from_child[1], 1);
    posix_spawn_file_actions_addclose(&actions, to_child[1]);
    posix_spawn_file_actions_addclose(&actions, from_child[0]);
    const std::string self = std::filesystem::canonical("/proc/self/exe");
    const std::string port_arg = std::to_string(port);
    const char* argv[] = {self.c_str(), "--probe-port", port_arg.c_str(), "--seconds", "0",
                          nullptr};
    if (posix_spawn(&pid_, self.c_str(), &actions, nullptr, const_cast<char**>(argv), environ) !=
        0) {
      pid_ = -1;
    }
    posix_spawn_file_actions_destroy(&actions);
    ::close(to_child[0]);
    ::close(from_child[1]);
    stdin_ = to_child[1];
    out_ = ::fdopen(from_child[0], "r");
    // Wait for "ready", so the child's connection set-up is not measured.
    ready_ = pid_ > 0 && ReadLine() == "ready";
  }

  // Ends the probing; the child's figures, or why there are none.
  std::string Stop() {
    ::close(stdin_);
    std::string figures = ready_ ? ReadLine() : "the prober did not start";
    if (pid_ > 0) ::waitpid(pid_, nullptr, 0);
    if (out_ != nullptr) std::fclose(out_);
    return figures;
  }

 private:
  std::string ReadLine() {
    char line[512];
    if (out_ == nullptr || std::fgets(line, sizeof line, out_) == nullptr) return "";
    std::string s(line);
    if (!s.empty() && s.back() == '\n') s.pop_back();
    return s;
  }

  pid_t pid_ = -1;
  int stdin_ = -1;
  FILE* out_ = nullptr;
  bool ready_ = false;
};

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
  std::printf("workload: %d robots at once, each its own token, channel and session of %.0f s: "
              "%lld mocap frames x %d markers (480 Hz), %lld sensor samples x %d joints (1 kHz), "
              "%zu batches of %d frames, %.1f MB serialized per robot (%.0f MB in all)\n",
              args.robots, args.session_s, static_cast<long long>(frames), config.markers_size(),
              static_cast<long long>(samples), config.sensors_size(), session.size(),
              args.batch_frames, bytes / 1e6, args.robots * bytes / 1e6);
  std::printf("robots' client threads: nice +%d against calibd's and the probers' (--fleet-nice)\n",
              args.fleet_nice);

  const std::string dir = std::filesystem::temp_directory_path() / "calib_ingest_bench";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir + "/solo");
  std::filesystem::create_directories(dir + "/fleet");

  const double raw_s = RawSqliteSeconds(dir + "/raw.db", payloads, 1, 1, 4096);
  std::printf("floor, raw SQLite (1 commit per batch, WAL, FULL): %.2f s  %.1f MB/s  %.0fx real "
              "time\n",
              raw_s, bytes / 1e6 / raw_s, args.session_s / raw_s);
  std::filesystem::remove(dir + "/raw.db");
  const double fleet_raw_s =
      RawSqliteSeconds(dir + "/raw-fleet.db", payloads, args.robots,
                                             kWriterBatchesPerCommit, kCalibdPageSizeBytes);
  std::printf("floor, raw SQLite, the fleet's %.0f MB (%d batches per commit, 16 KiB pages, WAL, "
              "FULL): %.2f s  "
              "%.1f MB/s  = %.1fx real time per robot if all %d share it\n",
              args.robots * bytes / 1e6, kWriterBatchesPerCommit, fleet_raw_s,
              args.robots * bytes / 1e6 / fleet_raw_s, args.session_s / fleet_raw_s, args.robots);
  std::filesystem::remove(dir + "/raw-fleet.db");

  {
    testing::CalibdProcess calibd = testing::CalibdProcess::StartOrDie(dir + "/solo", args.calibd_flags);
    std::vector<Robot> solo(1);
    solo[0].id = "solo-0";
    SetUpRobot(calibd, solo[0]);
    UploadAll(calibd, session, solo);
    if (solo[0].setup_error.empty() && solo[0].status.ok()) {
      std::printf("floor, 1 robot end to end: %.2f s  %.1f MB/s  %.0fx real time  = %.0f%% of "
                  "raw SQLite\n",
                  solo[0].wall_s, bytes / 1e6 / solo[0].wall_s, args.session_s / solo[0].wall_s,
                  100 * raw_s / solo[0].wall_s);
    } else {
      PrintFleet(solo, args.session_s, solo[0].wall_s, bytes);
    }
    calibd.Terminate();
  }

  testing::CalibdProcess calibd = testing::CalibdProcess::StartOrDie(dir + "/fleet", args.calibd_flags);
  std::printf("fleet calibd on port %d (pid %d)\n", calibd.port(), calibd.pid());
  std::fflush(stdout);
  std::vector<Robot> robots(args.robots);
  for (int r = 0; r < args.robots; ++r) {
    robots[r].id = "fleet-" + std::to_string(r);
    SetUpRobot(calibd, robots[r]);
  }
  const double idle_rss_mb = ProcStatusKb(calibd.pid(), "VmRSS:") / 1024.0;
  std::atomic<bool> stop{false};
  HealthProbe probe;
  std::shared_ptr<grpc::Channel> probe_channel = OwnChannel(calibd, -1);
  probe_channel->WaitForConnected(std::chrono::system_clock::now() + std::chrono::seconds(10));
  std::thread prober([&] { probe = ProbeHealth(probe_channel, stop); });
  SeparateProber separate_prober(calibd.port());
  const auto start = Clock::now();
  const double server_cpu0 = ProcessCpuSeconds(calibd.pid());
  const double self_cpu0 = ProcessCpuSeconds(getpid());
  const MachineCpu machine0 = ReadMachineCpu();
  UploadAll(calibd, session, robots, args.fleet_nice);
  const double fleet_s = Seconds(start);
  const double server_cpu_s = ProcessCpuSeconds(calibd.pid()) - server_cpu0;
  const double clients_cpu_s = ProcessCpuSeconds(getpid()) - self_cpu0;
  const MachineCpu machine1 = ReadMachineCpu();
  const double machine_busy_s = machine1.busy_s - machine0.busy_s;
  const double machine_total_s = machine1.total_s - machine0.total_s;
  stop = true;
  prober.join();
  const std::string separate_figures = separate_prober.Stop();
  PrintFleet(robots, args.session_s, fleet_s, bytes);
  std::printf("health from the bench process during the fleet ingest: %zu checks ok, %d failed%s%s; latency p50 %.1f ms  "
              "p99 %.1f ms  max %.1f ms\n",
              probe.latencies_ms.size(), probe.failures, probe.failures ? ", first: " : "",
              probe.first_failure.c_str(), Percentile(probe.latencies_ms, 0.5),
              Percentile(probe.latencies_ms, 0.99), Percentile(probe.latencies_ms, 1));
  std::printf("health from a separate process (no uploads in it) during the fleet ingest: %s\n",
              separate_figures.c_str());
  std::printf("health checks slower than 50 ms: %zu of %zu, started at", probe.slow_at_s.size(),
              probe.latencies_ms.size());
  for (double t : probe.slow_at_s) std::printf(" %.2f", t);
  std::printf(" s into the fleet ingest (of %.2f s)\n", fleet_s);
  // The clients share the machine: what they burn is CPU the server and the
  // prober did not get (robots on their own machines would not take it).
  std::printf("CPU during the fleet ingest: calibd %.1f s, the %d clients + prober %.1f s, of "
              "%.1f s available (%.1f s wall x %u cores)\n",
              server_cpu_s, args.robots, clients_cpu_s,
              fleet_s * std::thread::hardware_concurrency(), fleet_s,
              std::thread::hardware_concurrency());
  // Whatever else runs on the machine takes CPU too; its share says how
  // much of the wall time is this bench's own.
  std::printf("CPU shares of the machine: calibd %.0f%%, bench clients %.0f%%, other processes "
              "%.0f%%, idle %.0f%%\n",
              100 * server_cpu_s / machine_total_s, 100 * clients_cpu_s / machine_total_s,
              100 * std::max(0.0, machine_busy_s - server_cpu_s - clients_cpu_s) / machine_total_s,
              100 * (machine_total_s - machine_busy_s) / machine_total_s);
  std::printf("calibd memory: peak (VmHWM) %.1f MB; %.1f MB before the fleet started\n",
              ProcStatusKb(calibd.pid(), "VmHWM:") / 1024.0, idle_rss_mb);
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
    if (!std::strcmp(argv[i], "--seconds")) args.session_s = std::atof(argv[i + 1]);
    if (!std::strcmp(argv[i], "--minutes")) args.session_s = 60 * std::atof(argv[i + 1]);
    if (!std::strcmp(argv[i], "--robots")) args.robots = std::atoi(argv[i + 1]);
    if (!std::strcmp(argv[i], "--batch-frames")) args.batch_frames = std::atoi(argv[i + 1]);
    if (!std::strcmp(argv[i], "--probe-port")) args.probe_port = std::atoi(argv[i + 1]);
    if (!std::strcmp(argv[i], "--calibd-flag")) args.calibd_flags.push_back(argv[i + 1]);
    if (!std::strcmp(argv[i], "--fleet-nice")) args.fleet_nice = std::atoi(argv[i + 1]);
  }
  if (args.probe_port > 0) return calib::bench::ProbeOnly(args.probe_port, args.session_s);
  if (args.robots < 1 || args.session_s <= 0 || args.batch_frames < 1 || args.fleet_nice < 0 ||
      args.fleet_nice > 19) {
    std::fprintf(stderr, "usage: %s [--robots N >= 1] [--seconds S > 0 | --minutes M] "
                 "[--batch-frames F >= 1] [--fleet-nice 0..19]\n", argv[0]);
    return 2;
  }
  return calib::bench::Main(args);
}
