// calibd: the calib server.
//
//   calibd --db /var/lib/calib/calib.db --listen 127.0.0.1:50051 --cores 2
//   calibd token create --db /var/lib/calib/calib.db --role robot --robot hand-1
//   calibd token list --db ...     calibd token revoke --db ... tok-1a2b3c4d5e
//   calibd token print --db ...    (the first-start admin token, alone on stdout)
#include <signal.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <iterator>
#include <optional>
#include <string>

#include <CLI/CLI.hpp>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/time/time.h"
#include "server/auth.h"
#include "server/log.h"
#include "server/server.h"
#include "storage/database.h"

namespace {

using calib::server::ServerOptions;
using calib::server::StreamLimits;

#ifndef CALIB_DEFAULT_MODELS_DIR
#define CALIB_DEFAULT_MODELS_DIR "models"
#endif

int Fail(const absl::Status& status) {
  std::fprintf(stderr, "calibd: %s\n", status.ToString().c_str());
  return status.code() == absl::StatusCode::kInvalidArgument ? 2 : 1;
}

int Serve(ServerOptions options) {
  // Block the stop signals in every thread (gRPC's and storage's inherit the
  // mask) so that only the sigwait below sees them.
  sigset_t stop_signals;
  sigemptyset(&stop_signals);
  sigaddset(&stop_signals, SIGTERM);
  sigaddset(&stop_signals, SIGINT);
  pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);
  signal(SIGPIPE, SIG_IGN);

  absl::StatusOr<std::unique_ptr<calib::server::Server>> server =
      calib::server::Server::Start(options);
  if (!server.ok()) return Fail(server.status());
  int signal_number = 0;
  sigwait(&stop_signals, &signal_number);
  CALIB_LOG("received %s", signal_number == SIGTERM ? "SIGTERM" : "SIGINT");
  (*server)->Shutdown();
  return 0;
}

absl::StatusOr<std::unique_ptr<calib::storage::Database>> OpenDb(const std::string& path) {
  if (path.empty()) return absl::InvalidArgumentError("db: missing (--db PATH)");
  return calib::storage::Database::Open({.path = path, .reader_connections = 1});
}

int TokenCreate(const std::string& db_path, const std::string& role_name,
                const std::string& robot_id, const std::string& label) {
  absl::StatusOr<calib::storage::Role> role = calib::server::ParseRole(role_name);
  if (!role.ok()) return Fail(role.status());
  absl::StatusOr<calib::server::NewToken> token = calib::server::MakeToken(*role, robot_id, label);
  if (!token.ok()) return Fail(token.status());
  auto db = OpenDb(db_path);
  if (!db.ok()) return Fail(db.status());
  if (absl::Status s = (*db)->CreateToken(token->row).get(); !s.ok()) return Fail(s);
  // The secret goes to stdout alone so scripts can capture it; it is never
  // shown again.
  std::fprintf(stderr, "created %s token %s%s\n", role_name.c_str(), token->row.id.c_str(),
               robot_id.empty() ? "" : (" for robots/" + robot_id).c_str());
  std::printf("%s\n", token->secret.c_str());
  return 0;
}

int TokenList(const std::string& db_path) {
  auto db = OpenDb(db_path);
  if (!db.ok()) return Fail(db.status());
  absl::StatusOr<std::vector<calib::storage::TokenRow>> tokens = (*db)->ListTokens();
  if (!tokens.ok()) return Fail(tokens.status());
  std::printf("%-16s %-7s %-20s %-20s %s\n", "ID", "ROLE", "ROBOT", "CREATED", "LABEL");
  for (const auto& t : *tokens) {
    std::printf("%-16s %-7s %-20s %-20s %s\n", t.id.c_str(),
                calib::server::RoleName(t.role).c_str(), t.robot_id.c_str(),
                absl::FormatTime("%Y-%m-%d %H:%M:%S", absl::FromUnixMicros(t.create_time_us),
                                 absl::UTCTimeZone())
                    .c_str(),
                t.label.c_str());
  }
  return 0;
}

int TokenRevoke(const std::string& db_path, const std::string& id) {
  auto db = OpenDb(db_path);
  if (!db.ok()) return Fail(db.status());
  if (absl::Status s = (*db)->RevokeToken(id).get(); !s.ok()) return Fail(s);
  std::fprintf(stderr, "revoked %s\n", id.c_str());
  return 0;
}

// The admin token calibd wrote on its first start (<db>.admin-token), checked
// against the database, printed alone on stdout with one newline: nothing
// else on stdout (no log line, no carriage return), so that
// `TOKEN=$(calibd token print --db ...)` through `docker exec` or
// `docker compose exec -T` captures exactly the token.
int TokenPrint(const std::string& db_path) {
  const std::string path = calib::server::AdminTokenPath(db_path);
  std::ifstream file(path);
  if (!file) {
    return Fail(absl::NotFoundError(absl::StrCat(
        "no admin token file ", path, " (calibd writes it when it first starts on an empty "
        "database; a new admin token: calibd token create --db ", db_path, " --role admin)")));
  }
  const std::string contents{std::istreambuf_iterator<char>(file), {}};
  const std::string secret(absl::StripAsciiWhitespace(contents));
  auto db = OpenDb(db_path);
  if (!db.ok()) return Fail(db.status());
  absl::StatusOr<std::optional<calib::storage::TokenRow>> row =
      (*db)->FindTokenByHash(calib::server::HashSecret(secret));
  if (!row.ok()) return Fail(row.status());
  if (!row->has_value() || (*row)->role != calib::storage::Role::kAdmin) {
    return Fail(absl::FailedPreconditionError(absl::StrCat(
        "the token in ", path, " is not an admin token of ", db_path,
        " (revoked?); a new one: calibd token create --db ", db_path, " --role admin")));
  }
  std::printf("%s\n", secret.c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"calibd: the calib server (robot hand joint-sensor calibration over gRPC)"};
  app.footer(
      "Example:\n  calibd --db /var/lib/calib/calib.db --listen 127.0.0.1:50051 --cores 2\n"
      "On first start an admin token is written to <db>.admin-token (mode 0600).");
  app.set_version_flag("--version", std::string(calib::server::kSoftwareVersion));
  ServerOptions options;
  options.service.models_dir = CALIB_DEFAULT_MODELS_DIR;
  if (const char* env = std::getenv("CALIB_MODELS_DIR")) options.service.models_dir = env;
  int64_t max_batch_bytes = options.service.limits.max_batch_bytes;
  app.add_option("--db", options.db_path, "SQLite database file (created if missing)");
  app.add_option("--listen", options.listen, "host:port to serve on (port 0: pick one)")
      ->capture_default_str();
  app.add_option("--port-file", options.port_file, "write the bound port to this file");
  app.add_option("--ready-fd", options.ready_fd,
                 "write the bound port to this inherited file descriptor when serving");
  app.add_option("--cores", options.cores,
                 "core budget for all pools; capped by the container's CPU quota")
      ->capture_default_str();
  app.add_option("--tls-cert", options.tls_cert, "PEM certificate chain (enables TLS)");
  app.add_option("--tls-key", options.tls_key, "PEM private key");
  app.add_flag("--allow-insecure-remote", options.allow_insecure_remote,
               "allow plaintext on non-loopback addresses");
  app.add_option("--models-dir", options.service.models_dir, "built-in models directory")
      ->capture_default_str();
  app.add_option("--max-batch-bytes", max_batch_bytes, "largest accepted upload batch")
      ->capture_default_str();
  app.add_option("--shutdown-grace-s", options.shutdown_grace_s,
                 "seconds in-flight calls get on SIGTERM")
      ->capture_default_str();
  int64_t max_inflight_mb = options.service.max_inflight_bytes >> 20;
  app.add_option("--max-inflight-mb", max_inflight_mb,
                 "uploaded MB awaiting their commit over all streams; past it uploads wait")
      ->capture_default_str();
  int64_t max_import_mb = options.service.max_import_bytes >> 20;
  app.add_option("--max-import-mb", max_import_mb,
                 "MB of files ImportMocap calls may hold at once, over all imports")
      ->check(CLI::Range(int64_t{1}, int64_t{65536}))
      ->capture_default_str();
  StreamLimits& streams = options.service.streams;
  double idle_timeout_s = absl::ToDoubleSeconds(streams.idle_timeout);
  app.add_option("--max-streams-per-token", streams.max_streams_per_principal,
                 "open streaming calls (uploads, reads, watches) one token may hold")
      ->capture_default_str();
  app.add_option("--max-streams", streams.max_streams_total,
                 "open streaming calls in all; health is NOT_SERVING while full")
      ->capture_default_str();
  app.add_option("--stream-idle-timeout-s", idle_timeout_s,
                 "end a stream with no progress for this long (UNAVAILABLE, with where to resume)")
      ->capture_default_str();
  app.add_option("--background-nice", options.background_nice,
                 "nice levels the storage writer, stream and calibration workers run below "
                 "gRPC's threads, so calls preempt bulk work (0..19, 0: same priority)")
      ->capture_default_str();
  app.add_option("--max-job-attempts", options.max_job_attempts,
                 "a calibration interrupted this many times (calibd died under it) fails "
                 "instead of running again")
      ->capture_default_str();

  // calibd token create|list|revoke: local administration on the database file.
  CLI::App* token = app.add_subcommand("token", "manage API tokens (works beside a running server)");
  token->require_subcommand(1);
  std::string token_db, role, robot, label, revoke_id;
  CLI::App* create = token->add_subcommand(
      "create", "create a token and print its secret once\n"
                "Example: calibd token create --db calib.db --role robot --robot hand-1");
  create->add_option("--db", token_db, "database file")->required();
  create->add_option("--role", role, "admin, robot or reader")->required();
  create->add_option("--robot", robot, "robot id (robot tokens only)");
  create->add_option("--label", label, "free-text label");
  CLI::App* list = token->add_subcommand("list", "list tokens (secrets are never shown)");
  list->add_option("--db", token_db, "database file")->required();
  CLI::App* revoke = token->add_subcommand("revoke", "revoke a token by id");
  revoke->add_option("--db", token_db, "database file")->required();
  revoke->add_option("id", revoke_id, "token id, e.g. tok-1a2b3c4d5e")->required();
  CLI::App* print = token->add_subcommand(
      "print", "print the first-start admin token (<db>.admin-token) alone on stdout, after "
               "checking it against the database\n"
               "Example: docker compose exec -T calibd calibd token print --db "
               "/var/lib/calib/calib.db");
  print->add_option("--db", token_db, "database file")->required();

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  if (*create) return TokenCreate(token_db, role, robot, label);
  if (*list) return TokenList(token_db);
  if (*revoke) return TokenRevoke(token_db, revoke_id);
  if (*print) return TokenPrint(token_db);
  options.service.limits.max_batch_bytes = max_batch_bytes;
  streams.idle_timeout = absl::Seconds(idle_timeout_s);
  options.service.max_inflight_bytes = max_inflight_mb << 20;
  options.service.max_import_bytes = max_import_mb << 20;
  return Serve(options);
}
