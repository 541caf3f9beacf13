// Shared plumbing of the calibctl commands: global flags, the lazily opened
// connection, output helpers and the exit-status convention.
//
// Each command group registers its subcommands with an Add*Commands function.
// A subcommand's CLI11 callback only stores its action in the context; main
// runs the action after parsing and turns a non-OK status into
//   calibctl: <CODE_NAME>: <message>
// on stderr and the exit status ExitCodeFor(status).
//
// Example (a new command):
//   CLI::App* cmd = parent->add_subcommand("ping", "Ping the server.");
//   SetExample(cmd, "calibctl ping");
//   cmd->callback([&ctx] { ctx.action = [&ctx]() -> absl::Status { ... }; });
#ifndef CALIB_CLIENT_CLI_COMMON_H_
#define CALIB_CLIENT_CLI_COMMON_H_

#include <google/protobuf/message.h>
#include <google/protobuf/timestamp.pb.h>

#include <functional>
#include <iosfwd>
#include <memory>
#include <nlohmann/json_fwd.hpp>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "formats/batching.h"
#include "client/client.h"

namespace CLI {
class App;
}  // namespace CLI

namespace calib::calibctl {

// Exit statuses: 0 success; 1 the health check found the server not
// serving (any health failure); 2 a usage error (bad flags, or connection
// settings that cannot be used: a bad token, an unreadable token or CA
// file, a bad config file); 10 + N a failure with
// gRPC/absl status code N (e.g. 13 INVALID_ARGUMENT, 15 NOT_FOUND,
// 19 FAILED_PRECONDITION, 24 UNAVAILABLE, 26 UNAUTHENTICATED).
inline constexpr int kExitUsage = 2;
int ExitCodeFor(const absl::Status& status);

struct GlobalFlags {
  client::ConnectionFlags connection;
  bool json = false;
  // Deadline of each unary call.
  double timeout_s = 30;
};

class CommandContext {
 public:
  GlobalFlags flags;
  // Set by the parsed subcommand's callback; run by main.
  std::function<absl::Status()> action;
  // When set, any failure exits with this status (health uses 1).
  std::optional<int> failure_exit_code;

  // Resolves the connection settings and opens the channel on first use;
  // settings that cannot be used make the command exit kExitUsage.
  absl::StatusOr<client::Connection*> Connect();
  // The resolved settings (after Connect()), for hints in error messages.
  const client::ConnectionOptions* options() const { return options_.get(); }

  // Sets the unary-call deadline from --timeout.
  void Prepare(grpc::ClientContext* context) const;

 private:
  std::unique_ptr<client::ConnectionOptions> options_;
  std::unique_ptr<client::Connection> connection_;
};

// Adds the example to a command's --help (shown after the options).
void SetExample(CLI::App* command, const std::string& example);

// Command groups (robot_commands.cc, session_commands.cc, transfer_commands.cc).
void AddRobotCommands(CLI::App& app, CommandContext& ctx);
void AddSessionCommands(CLI::App& app, CommandContext& ctx);
void AddTransferCommands(CLI::App& app, CommandContext& ctx);

// What `calibctl upload` takes; also used by `calibctl simulate --upload`.
struct UploadFlags {
  std::string session;
  std::string mocap_path;
  std::string sensors_path;
  std::string mocap_units = "mm";
  int64_t batch_frames = formats::kDefaultMocapFramesPerBatch;
  bool resume = false;
  bool seal = false;
};

// Reads, checks and uploads the CSV files as `calibctl upload` does,
// printing its progress and summary; with `json_out`, silently, leaving the
// summary `upload --json` would print there.
absl::Status UploadFiles(CommandContext& ctx, const UploadFlags& flags,
                         nlohmann::json* json_out = nullptr);

// calibctl simulate (simulate_command.cc).
void AddSimulateCommand(CLI::App& app, CommandContext& ctx);

// Prints `message` as JSON with proto field names, fields with default values
// included, to stdout.
void PrintJson(const google::protobuf::Message& message);

// RFC 3339 ("2024-05-01T12:00:00Z"), or "-" when unset.
std::string FormatTime(const google::protobuf::Timestamp& timestamp);
// "1.5 MB", "812 B".
std::string FormatBytes(int64_t bytes);
// "1:05", "1:02:03".
std::string FormatClock(absl::Duration duration);

// Left-aligned text columns separated by two spaces.
class Table {
 public:
  explicit Table(std::vector<std::string> header) { rows_.push_back(std::move(header)); }
  void AddRow(std::vector<std::string> row) { rows_.push_back(std::move(row)); }
  void Print(std::ostream& out) const;

 private:
  std::vector<std::vector<std::string>> rows_;
};

// The error line main prints: "calibctl: CODE: message", with a hint about
// the token for UNAUTHENTICATED when none was configured.
std::string FormatError(const absl::Status& status, const client::ConnectionOptions* options);

}  // namespace calib::calibctl

#endif  // CALIB_CLIENT_CLI_COMMON_H_
