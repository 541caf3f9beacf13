#include "server/server.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
#include <grpcpp/resource_quota.h>
#include <grpcpp/security/server_credentials.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>

#include "absl/strings/match.h"
#include "absl/strings/str_format.h"
#include "server/auth.h"
#include "server/log.h"

namespace calib::server {
namespace {

// gRPC's sync server runs each call on its own thread; uploads hold theirs
// for the whole stream but mostly wait on the network or on fsync, so the
// thread ceiling is a multiple of the core budget rather than equal to it.
constexpr int kGrpcThreadsPerCore = 16;

// Upload workers at most (ServiceOptions::upload_workers).
constexpr int kMaxUploadWorkers = 2;

// Bytes a client may send on a stream beyond the message being read.
constexpr int kStreamLookaheadBytes = 256 << 10;

absl::StatusOr<std::string> ReadFile(const std::string& path, const std::string& what) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::InvalidArgumentError(absl::StrFormat("%s: cannot read %s", what, path));
  return std::string(std::istreambuf_iterator<char>(in), {});
}

// Host part of "host:port" / "[v6]:port".
std::string HostOf(const std::string& listen) {
  if (absl::StartsWith(listen, "[")) return listen.substr(1, listen.find(']') - 1);
  return listen.substr(0, listen.rfind(':'));
}

// "localhost" exactly, or an IP literal in 127.0.0.0/8, ::1 or
// ::ffff:127.0.0.0/104. Any other name is not loopback whatever it resolves
// to today: "127.0.0.1.nip.io" is a public DNS name.
bool IsLoopback(const std::string& host) {
  if (host == "localhost") return true;
  in_addr v4;
  if (::inet_pton(AF_INET, host.c_str(), &v4) == 1) return (ntohl(v4.s_addr) >> 24) == 127;
  in6_addr v6;
  if (::inet_pton(AF_INET6, host.c_str(), &v6) == 1) {
    return IN6_IS_ADDR_LOOPBACK(&v6) || (IN6_IS_ADDR_V4MAPPED(&v6) && v6.s6_addr[12] == 127);
  }
  return false;
}

// Writes `contents` to `path` atomically (temp file + rename) with `mode`.
absl::Status WriteFileAtomically(const std::string& path, const std::string& contents, int mode) {
  const std::string tmp = path + ".tmp";
  int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC, mode);
  if (fd < 0) return absl::UnavailableError(absl::StrFormat("cannot write %s", tmp));
  ::fchmod(fd, mode);
  bool ok = ::write(fd, contents.data(), contents.size()) == static_cast<ssize_t>(contents.size());
  ok = ::fsync(fd) == 0 && ok;
  ::close(fd);
  if (!ok || ::rename(tmp.c_str(), path.c_str()) != 0) {
    return absl::UnavailableError(absl::StrFormat("cannot write %s", path));
  }
  return absl::OkStatus();
}

// First start: no token exists, so make an admin token and leave its secret
// in a 0600 file beside the database for the operator.
absl::Status BootstrapAdminToken(storage::Database& db, const std::string& db_path) {
  absl::StatusOr<std::vector<storage::TokenRow>> tokens = db.ListTokens();
  if (!tokens.ok()) return tokens.status();
  if (!tokens->empty()) return absl::OkStatus();
  absl::StatusOr<NewToken> token = MakeToken(storage::Role::kAdmin, "", "bootstrap admin");
  if (!token.ok()) return token.status();
  const std::string path = AdminTokenPath(db_path);
  if (absl::Status s = WriteFileAtomically(path, token->secret + "\n", 0600); !s.ok()) return s;
  if (absl::Status s = db.CreateToken(token->row).get(); !s.ok()) return s;
  CALIB_LOG("first start: admin token %s written to %s", token->row.id, path);
  return absl::OkStatus();
}

}  // namespace

std::string AdminTokenPath(const std::string& db_path) { return db_path + ".admin-token"; }

absl::Status ServerOptions::Validate() const {
  if (db_path.empty()) return absl::InvalidArgumentError("db: missing (--db PATH)");
  if (listen.find(':') == std::string::npos) {
    return absl::InvalidArgumentError(
        absl::StrFormat("listen is \"%s\"; must be host:port", listen));
  }
  if (cores < 1) {
    return absl::InvalidArgumentError(absl::StrFormat("cores is %d; must be >= 1", cores));
  }
  if (tls_cert.empty() != tls_key.empty()) {
    return absl::InvalidArgumentError("tls-cert and tls-key: give both or neither");
  }
  if (tls_cert.empty() && !allow_insecure_remote && !IsLoopback(HostOf(listen))) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "listen is \"%s\", not a loopback address, and TLS is off: give --tls-cert/--tls-key, "
        "or --allow-insecure-remote if the network is trusted",
        listen));
  }
  if (!(shutdown_grace_s >= 0)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("shutdown_grace_s is %f; must be >= 0", shutdown_grace_s));
  }
  if (background_nice < 0 || background_nice > 19) {
    return absl::InvalidArgumentError(
        absl::StrFormat("background_nice is %d; must be in 0..19", background_nice));
  }
  if (max_job_attempts < 1) {
    return absl::InvalidArgumentError(
        absl::StrFormat("max_job_attempts is %d; must be >= 1", max_job_attempts));
  }
  return service.Validate();
}

absl::StatusOr<std::unique_ptr<Server>> Server::Start(const ServerOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  absl::StatusOr<CoreBudget> budget = CoreBudget::Detect(options.cores);
  if (!budget.ok()) return budget.status();
  budget->ApplyToEnvironment();
  CALIB_LOG("core budget: %s", budget->explanation());

  std::unique_ptr<Server> server(new Server(*budget));
  server->shutdown_grace_s_ = options.shutdown_grace_s;
  const std::function<void()> background = BackgroundThreadStart(options.background_nice);
  absl::StatusOr<std::unique_ptr<storage::Database>> db =
      storage::Database::Open({.path = options.db_path, .writer_thread_start = background});
  if (!db.ok()) return db.status();
  server->db_ = std::move(*db);
  if (absl::Status s = BootstrapAdminToken(*server->db_, options.db_path); !s.ok()) return s;
  // Upload workers from the core budget too: up to two, which keep ahead
  // of the one storage writer they feed.
  ServiceOptions service_options = options.service;
  service_options.upload_workers = std::min(budget->cores(), kMaxUploadWorkers);
  service_options.worker_thread_start = background;
  server->service_ = std::make_unique<CalibServiceImpl>(server->db_.get(), service_options);
  // Calibration workers: the whole core budget, one slot each; a job's
  // parallel passes borrow the idle workers' slots (calib/thread_budget.h).
  server->jobs_ = std::make_unique<CalibrationJobs>(
      server->db_.get(),
      JobsOptions{.workers = budget->cores(),
                  .models_dir = options.service.models_dir,
                  .max_attempts = options.max_job_attempts,
                  .worker_thread_start = background});
  if (absl::Status s = server->jobs_->Start(); !s.ok()) return s;
  server->service_->AttachJobs(server->jobs_.get());
  // Health says NOT_SERVING while every stream slot is taken.
  server->service_->SetCapacityListener(
      [raw = server.get()](bool can_take_work) { raw->SetStreamsAvailable(can_take_work); });

  // Credentials: TLS when configured, else plaintext (loopback-only unless
  // allowed above).
  std::shared_ptr<grpc::ServerCredentials> credentials = grpc::InsecureServerCredentials();
  if (!options.tls_cert.empty()) {
    absl::StatusOr<std::string> cert = ReadFile(options.tls_cert, "tls-cert");
    if (!cert.ok()) return cert.status();
    absl::StatusOr<std::string> key = ReadFile(options.tls_key, "tls-key");
    if (!key.ok()) return key.status();
    grpc::SslServerCredentialsOptions ssl;
    ssl.pem_key_cert_pairs.push_back({*key, *cert});
    credentials = grpc::SslServerCredentials(ssl);
  }

  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  builder.AddListeningPort(options.listen, credentials, &server->port_);
  builder.RegisterService(server->service_.get());
  // gRPC's own size check sits above ours so that clients get calib's
  // clearer RESOURCE_EXHAUSTED message naming the limit: above twice the
  // largest batch, and above the largest model bundle a CreateRobot carries
  // (its config and framing within the 1 MB margin).
  builder.SetMaxReceiveMessageSize(static_cast<int>(std::min<int64_t>(
      std::max(2 * options.service.limits.max_batch_bytes,
               options.service.bundle_limits.max_total_bytes) +
          (1 << 20),
      INT32_MAX)));
  // HTTP/2 flow control is the backpressure on uploads: a stream gets the
  // window for the message its reactor is reading plus this lookahead, and
  // no more (BDP probing would widen it to megabytes per connection, which
  // a hundred robots turn into hundreds of MB buffered in calibd).
  builder.AddChannelArgument(GRPC_ARG_HTTP2_BDP_PROBE, 0);
  builder.AddChannelArgument(GRPC_ARG_HTTP2_STREAM_LOOKAHEAD_BYTES, kStreamLookaheadBytes);
  grpc::ResourceQuota quota("calibd");
  quota.SetMaxThreads(budget->cores() * kGrpcThreadsPerCore);
  builder.SetResourceQuota(quota);
  builder.SetSyncServerOption(grpc::ServerBuilder::SyncServerOption::NUM_CQS, budget->cores());
  builder.SetSyncServerOption(grpc::ServerBuilder::SyncServerOption::MAX_POLLERS, budget->cores());
  server->grpc_server_ = builder.BuildAndStart();
  if (!server->grpc_server_ || server->port_ == 0) {
    return absl::UnavailableError(
        absl::StrFormat("cannot listen on %s (in use, or not a local address?)", options.listen));
  }
  {
    absl::MutexLock lock(&server->health_mu_);
    server->health_ = server->grpc_server_->GetHealthCheckService();
    server->health_->SetServingStatus(server->streams_available_);
  }

  if (!options.port_file.empty()) {
    if (absl::Status s =
            WriteFileAtomically(options.port_file, absl::StrCat(server->port_, "\n"), 0644);
        !s.ok()) {
      return s;
    }
  }
  if (options.ready_fd >= 0) {
    const std::string port = absl::StrCat(server->port_, "\n");
    (void)!::write(options.ready_fd, port.data(), port.size());
    ::close(options.ready_fd);
  }
  CALIB_LOG("serving on %s (port %d, %s) with database %s", options.listen, server->port_,
            options.tls_cert.empty() ? "plaintext" : "TLS", options.db_path);
  return server;
}

void Server::SetStreamsAvailable(bool available) {
  absl::MutexLock lock(&health_mu_);
  streams_available_ = available;
  if (health_ != nullptr) health_->SetServingStatus(available);
}

void Server::Shutdown() {
  if (shut_down_) return;
  shut_down_ = true;
  CALIB_LOG("shutting down: health NOT_SERVING, finishing in-flight batches (grace %.1f s)",
            shutdown_grace_s_);
  {
    absl::MutexLock lock(&health_mu_);
    health_->SetServingStatus(false);
    health_ = nullptr;  // stays NOT_SERVING: streams ending now do not flip it back
  }
  service_->BeginShutdown();
  grpc_server_->Shutdown(std::chrono::system_clock::now() +
                         std::chrono::milliseconds(static_cast<int64_t>(shutdown_grace_s_ * 1000)));
  grpc_server_->Wait();
  // Running calibrations are interrupted and go back to QUEUED (the attempt
  // not counted): they run again after the next start.
  jobs_->Shutdown();
  // Every acknowledged batch was committed before its ack; drain the rest.
  db_->Flush();
  db_.reset();
  CALIB_LOG("stopped");
}

Server::~Server() {
  if (grpc_server_) Shutdown();
}

}  // namespace calib::server
