// calibd's server: storage, the gRPC services, health, reflection, TLS, and an
// orderly shutdown.
//
// Start() opens the database (creating the first admin token in a 0600 file
// beside it on first start), builds the gRPC server on the core budget and
// starts serving. Shutdown() flips health to NOT_SERVING, lets uploads finish
// their current batch, waits up to `shutdown_grace_s` for in-flight calls,
// cancels the rest and drains the storage writer: nothing acknowledged is lost.
//
// Example:
//   auto server = Server::Start(options);
//   if (!server.ok()) { fprintf(stderr, "%s\n", server.status().ToString().c_str()); return 1; }
//   WaitForSignal();
//   (*server)->Shutdown();
#ifndef CALIB_SERVER_SERVER_H_
#define CALIB_SERVER_SERVER_H_

#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "server/calib_service.h"
#include "server/calibration_jobs.h"
#include "server/core_budget.h"
#include "server/thread_priority.h"

namespace calib::server {

struct ServerOptions {
  // SQLite file (required).
  std::string db_path;
  // host:port; port 0 picks a free port (see port_file).
  std::string listen = "127.0.0.1:50051";
  // If set, the bound port is written here once serving (tests, scripts).
  std::string port_file;
  // If >= 0, the bound port is written to this file descriptor (then closed)
  // once serving: lets a parent process wait for readiness without polling.
  int ready_fd = -1;
  // Cores requested; the budget is capped by the container quota.
  int cores = 2;
  // PEM files; both or neither.
  std::string tls_cert;
  std::string tls_key;
  // Without TLS only loopback addresses are accepted unless this is set
  // (e.g. inside a container whose port is published to loopback only).
  bool allow_insecure_remote = false;
  // Seconds in-flight calls get to finish on shutdown.
  double shutdown_grace_s = 10;
  // A job whose every one of this many starts was interrupted (calibd died
  // under it) ends FAILED at the next start instead of running again, so a
  // job that crashes calibd cannot crash-loop it (>= 1).
  int max_job_attempts = 3;
  // Nice levels the bulk-work threads (storage writer, stream workers,
  // calibration workers) run below gRPC's threads, so that calls, health
  // included, preempt bulk work (thread_priority.h); 0..19, 0 = same.
  int background_nice = kDefaultBackgroundNice;
  ServiceOptions service;

  absl::Status Validate() const;
};

class Server {
 public:
  static absl::StatusOr<std::unique_ptr<Server>> Start(const ServerOptions& options);
  ~Server();

  int port() const { return port_; }
  const CoreBudget& budget() const { return budget_; }
  // Idempotent; see the file comment.
  void Shutdown();

 private:
  Server(CoreBudget budget) : budget_(budget) {}
  // Health follows the stream supervisor's capacity until shutdown.
  void SetStreamsAvailable(bool available);

  CoreBudget budget_;
  std::unique_ptr<storage::Database> db_;
  std::unique_ptr<CalibServiceImpl> service_;
  std::unique_ptr<CalibrationJobs> jobs_;
  std::unique_ptr<grpc::Server> grpc_server_;
  double shutdown_grace_s_ = 10;
  int port_ = 0;
  bool shut_down_ = false;
  absl::Mutex health_mu_;
  grpc::HealthCheckServiceInterface* health_ ABSL_GUARDED_BY(health_mu_) = nullptr;
  bool streams_available_ ABSL_GUARDED_BY(health_mu_) = true;
};

// Where the first admin token is written: "<db_path>.admin-token".
std::string AdminTokenPath(const std::string& db_path);

}  // namespace calib::server

#endif  // CALIB_SERVER_SERVER_H_
