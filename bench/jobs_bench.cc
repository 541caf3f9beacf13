// Calibration jobs on a real calibd (issue 5's benchmark).
//
// Workload: calibd with --cores 2 on a fresh database; four robots, each a
// simulated reference session (tracking of --minutes, default 10, plus two
// 30 s loop sessions) uploaded by calibctl. Then:
//  1. throughput: four calibrations queued at once (one per robot), jobs per
//     hour from the first create to the last finish, and each job's own
//     start-to-finish time;
//  2. latency under upload load: one more calibration while four robots
//     each upload a fresh copy of their tracking session;
//  3. health-check latency (p50/p99) probed every 20 ms, idle and while
//     jobs run.
// Prints the figures with the workload; asserts nothing.
//
//   build/bench/jobs_bench [--minutes 10]
// (CALIBD / CALIBCTL default to build/server/calibd and build/client/calibctl.)
#include <grpcpp/grpcpp.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "grpc_health/v1/health.grpc.pb.h"
#include "tests/calibd_process.h"

namespace {

using calib::testing::CalibdProcess;
using calib::testing::RunCommand;
using Clock = std::chrono::steady_clock;

double Since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

// Health probes every 20 ms into the current phase's bucket.
class HealthProbe {
 public:
  explicit HealthProbe(std::shared_ptr<grpc::Channel> channel)
      : stub_(grpc::health::v1::Health::NewStub(channel)), thread_([this] { Run(); }) {}
  ~HealthProbe() {
    stop_ = true;
    thread_.join();
  }
  void Phase(int p) { phase_ = p; }
  std::vector<double> Take(int p) {
    std::lock_guard<std::mutex> lock(mu_);
    std::vector<double> v = samples_[p];
    std::sort(v.begin(), v.end());
    return v;
  }

 private:
  void Run() {
    while (!stop_) {
      grpc::ClientContext context;
      context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
      grpc::health::v1::HealthCheckRequest request;
      grpc::health::v1::HealthCheckResponse response;
      const auto t0 = Clock::now();
      const grpc::Status s = stub_->Check(&context, request, &response);
      const double ms = 1e3 * Since(t0);
      if (s.ok()) {
        std::lock_guard<std::mutex> lock(mu_);
        samples_[phase_].push_back(ms);
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  }
  std::unique_ptr<grpc::health::v1::Health::Stub> stub_;
  std::atomic<bool> stop_{false};
  std::atomic<int> phase_{0};
  std::mutex mu_;
  std::vector<double> samples_[3];
  std::thread thread_;
};

double Percentile(const std::vector<double>& sorted, double p) {
  if (sorted.empty()) return 0;
  return sorted[std::min(sorted.size() - 1, static_cast<size_t>(p * sorted.size()))];
}

calib::v1::Calibration Get(calib::v1::CalibService::Stub& stub, const CalibdProcess& calibd,
                           const std::string& name) {
  grpc::ClientContext context;
  calibd.Authorize(context);
  calib::v1::GetCalibrationRequest request;
  request.set_name(name);
  calib::v1::Calibration c;
  stub.GetCalibration(&context, request, &c);
  return c;
}

std::string Create(calib::v1::CalibService::Stub& stub, const CalibdProcess& calibd,
                   const std::string& robot, const std::string& id) {
  grpc::ClientContext context;
  calibd.Authorize(context);
  calib::v1::CreateCalibrationRequest request;
  request.set_parent("robots/" + robot);
  request.set_calibration_id(id);
  for (const char* s : {"tracking", "loop-th-ff", "loop-th-mf"}) {
    request.mutable_calibration()->add_sessions("robots/" + robot + "/sessions/" + s);
  }
  calib::v1::Calibration c;
  const grpc::Status s = stub.CreateCalibration(&context, request, &c);
  if (!s.ok()) {
    std::fprintf(stderr, "create %s/%s: %s\n", robot.c_str(), id.c_str(),
                 s.error_message().c_str());
    std::exit(1);
  }
  return c.name();
}

bool Terminal(const calib::v1::Calibration& c) {
  return c.state() == calib::v1::Calibration::SUCCEEDED ||
         c.state() == calib::v1::Calibration::FAILED ||
         c.state() == calib::v1::Calibration::CANCELLED;
}

double JobSeconds(const calib::v1::Calibration& c) {
  return static_cast<double>(c.finish_time().seconds() - c.start_time().seconds()) +
         1e-9 * (c.finish_time().nanos() - c.start_time().nanos());
}

// Polls until every calibration is terminal (a status poll, not a sync).
std::vector<calib::v1::Calibration> WaitAll(calib::v1::CalibService::Stub& stub,
                                            const CalibdProcess& calibd,
                                            const std::vector<std::string>& names) {
  while (true) {
    std::vector<calib::v1::Calibration> out;
    for (const std::string& n : names) out.push_back(Get(stub, calibd, n));
    if (std::all_of(out.begin(), out.end(), Terminal)) return out;
    std::this_thread::sleep_for(std::chrono::milliseconds(250));
  }
}

}  // namespace

int main(int argc, char** argv) {
  double minutes = 10;
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--minutes") && i + 1 < argc) {
      minutes = std::atof(argv[++i]);
    } else {
      std::fprintf(stderr, "usage: %s [--minutes M]\n", argv[0]);
      return 2;
    }
  }
  setenv("CALIBD", "build/server/calibd", /*overwrite=*/0);
  setenv("CALIBCTL", "build/client/calibctl", 0);
  const std::string calibctl = std::getenv("CALIBCTL");
  char tmpl[] = "/tmp/calib-jobs-bench.XXXXXX";
  const std::string dir = mkdtemp(tmpl);
  CalibdProcess calibd = CalibdProcess::StartOrDie(dir, {"--cores", "2"});
  const std::vector<std::string> server = {calibctl, "--server",
                                           "127.0.0.1:" + std::to_string(calibd.port()), "--token",
                                           calibd.admin_token()};
  auto run = [&](std::vector<std::string> args) {
    std::vector<std::string> argv_full = server;
    argv_full.insert(argv_full.end(), args.begin(), args.end());
    std::string out;
    if (RunCommand(argv_full, &out) != 0) {
      std::fprintf(stderr, "failed: %s\n%s\n", args[0].c_str(), out.c_str());
      std::exit(1);
    }
  };
  std::printf(
      "workload: calibd --cores 2; 4 robots x (%.0f-minute tracking at 480 Hz + 2 loop "
      "sessions of 30 s), uploaded by calibctl\n",
      minutes);
  const auto t_prep = Clock::now();
  for (int r = 0; r < 4; ++r) {
    run({"simulate", "--out", dir + "/sim" + std::to_string(r), "--seed", std::to_string(40 + r),
         "--duration-s", std::to_string(60 * minutes), "--loop-duration-s", "30", "--loops",
         "th-ff,th-mf", "--upload", "hand" + std::to_string(r)});
  }
  std::printf("prepared in %.0f s\n", Since(t_prep));

  auto stub = calibd.Stub();
  HealthProbe probe(calibd.Channel());
  std::this_thread::sleep_for(std::chrono::seconds(3));  // idle health baseline

  // 1. Throughput: four jobs queued at once.
  probe.Phase(1);
  const auto t0 = Clock::now();
  std::vector<std::string> names;
  for (int r = 0; r < 4; ++r)
    names.push_back(Create(*stub, calibd, "hand" + std::to_string(r), "t"));
  std::vector<calib::v1::Calibration> done = WaitAll(*stub, calibd, names);
  const double wall = Since(t0);
  probe.Phase(2);
  double sum_job = 0;
  for (const auto& c : done) {
    if (c.state() != calib::v1::Calibration::SUCCEEDED) {
      std::fprintf(stderr, "%s: %s\n", c.name().c_str(), c.error_message().c_str());
    }
    sum_job += JobSeconds(c);
  }
  std::printf(
      "throughput: 4 jobs in %.1f s wall on 2 cores = %.0f jobs/hour; mean job %.1f s "
      "start to finish\n",
      wall, 4 * 3600 / wall, sum_job / 4);

  // 2. Latency while four robots upload.
  for (int r = 0; r < 4; ++r) {
    run({"session", "create", "hand" + std::to_string(r), "again", "--kind", "tracking"});
  }
  std::vector<std::thread> uploads;
  std::atomic<int> upload_failures{0};
  const auto t_up = Clock::now();
  for (int r = 0; r < 4; ++r) {
    uploads.emplace_back([&, r] {
      std::vector<std::string> a = server;
      const std::string sim = dir + "/sim" + std::to_string(r);
      for (const std::string& s :
           {std::string("upload"), "hand" + std::to_string(r) + "/again", std::string("--mocap"),
            sim + "/tracking.mocap.csv", std::string("--sensors"), sim + "/tracking.sensors.csv"}) {
        a.push_back(s);
      }
      std::string out;
      if (RunCommand(a, &out) != 0) ++upload_failures;
    });
  }
  const std::string busy = Create(*stub, calibd, "hand0", "under-load");
  const calib::v1::Calibration busy_done = WaitAll(*stub, calibd, {busy}).front();
  for (std::thread& t : uploads) t.join();
  std::printf(
      "under load: one job took %.1f s start to finish while 4 robots uploaded (uploads "
      "took %.1f s, %d failed); in the throughput phase, beside one other job, it took %.1f s\n",
      JobSeconds(busy_done), Since(t_up), upload_failures.load(), JobSeconds(done[0]));

  const std::vector<double> idle = probe.Take(0), jobs = probe.Take(1);
  std::printf(
      "health Check latency: idle p50 %.2f ms p99 %.2f ms (%zu probes); while 4 jobs ran "
      "p50 %.2f ms p99 %.2f ms (%zu probes)\n",
      Percentile(idle, 0.5), Percentile(idle, 0.99), idle.size(), Percentile(jobs, 0.5),
      Percentile(jobs, 0.99), jobs.size());
  return 0;
}
