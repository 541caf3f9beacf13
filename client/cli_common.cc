#include "client/cli_common.h"

#include <google/protobuf/util/json_util.h>
#include <google/protobuf/util/time_util.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <iostream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace calib::calibctl {

int ExitCodeFor(const absl::Status& status) {
  if (status.ok()) return 0;
  return 10 + static_cast<int>(status.code());
}

absl::StatusOr<client::Connection*> CommandContext::Connect() {
  if (connection_ != nullptr) return connection_.get();
  absl::StatusOr<client::ConnectionOptions> options =
      client::ResolveConnectionOptions(flags.connection);
  if (!options.ok()) {
    // The settings the user gave (a token that cannot be sent, an unreadable
    // token or CA file, a bad config file) are wrong: a usage error, unless
    // the command has its own failure status (health).
    if (!failure_exit_code) failure_exit_code = kExitUsage;
    return options.status();
  }
  options_ = std::make_unique<client::ConnectionOptions>(*std::move(options));
  absl::StatusOr<std::unique_ptr<client::Connection>> connection =
      client::Connection::Open(*options_);
  if (!connection.ok()) return connection.status();
  connection_ = *std::move(connection);
  return connection_.get();
}

void CommandContext::Prepare(grpc::ClientContext* context) const {
  client::SetTimeout(context, absl::Seconds(flags.timeout_s));
}

void SetExample(CLI::App* command, const std::string& example) {
  command->footer("\nExample:\n" + example +
                  "\n\nGlobal flags (--server, --token, --json, --timeout, ...) may also follow the "
                  "subcommand: see `calibctl --help`.\n");
}

void PrintJson(const google::protobuf::Message& message) {
  google::protobuf::util::JsonPrintOptions options;
  options.add_whitespace = true;
  options.preserve_proto_field_names = true;
  options.always_print_primitive_fields = true;
  std::string json;
  auto status = google::protobuf::util::MessageToJsonString(message, &json, options);
  if (!status.ok()) {
    std::cerr << "calibctl: INTERNAL: cannot print JSON: " << status.message() << "\n";
    return;
  }
  std::cout << json;
  if (json.empty() || json.back() != '\n') std::cout << "\n";
}

std::string FormatTime(const google::protobuf::Timestamp& timestamp) {
  if (timestamp.seconds() == 0 && timestamp.nanos() == 0) return "-";
  return google::protobuf::util::TimeUtil::ToString(timestamp);
}

std::string FormatBytes(int64_t bytes) {
  if (bytes < 1000) return absl::StrCat(bytes, " B");
  if (bytes < 1000 * 1000) return absl::StrFormat("%.1f kB", bytes / 1e3);
  if (bytes < int64_t{1000} * 1000 * 1000) return absl::StrFormat("%.1f MB", bytes / 1e6);
  return absl::StrFormat("%.2f GB", bytes / 1e9);
}

std::string FormatClock(absl::Duration duration) {
  int64_t seconds = std::max<int64_t>(0, absl::ToInt64Seconds(duration));
  if (seconds >= 3600) {
    return absl::StrFormat("%d:%02d:%02d", seconds / 3600, seconds / 60 % 60, seconds % 60);
  }
  return absl::StrFormat("%d:%02d", seconds / 60, seconds % 60);
}

void Table::Print(std::ostream& out) const {
  std::vector<size_t> widths;
  for (const auto& row : rows_) {
    widths.resize(std::max(widths.size(), row.size()), 0);
    for (size_t i = 0; i < row.size(); ++i) widths[i] = std::max(widths[i], row[i].size());
  }
  for (const auto& row : rows_) {
    std::string line;
    for (size_t i = 0; i < row.size(); ++i) {
      line += row[i];
      if (i + 1 < row.size()) line += std::string(widths[i] - row[i].size() + 2, ' ');
    }
    out << line << "\n";
  }
}

std::string FormatError(const absl::Status& status, const client::ConnectionOptions* options) {
  std::string line =
      absl::StrCat("calibctl: ", absl::StatusCodeToString(status.code()), ": ", status.message());
  if (status.code() == absl::StatusCode::kUnauthenticated &&
      (options == nullptr || options->token.empty())) {
    absl::StrAppend(&line,
                    "\n  hint: no token configured; use --token, --token-file, $CALIB_TOKEN or "
                    "token_file in ",
                    client::ConfigFilePath());
  }
  if (status.code() == absl::StatusCode::kUnavailable && options != nullptr) {
    absl::StrAppend(&line, "\n  hint: is calibd running at ", options->server,
                    "? (--server or $CALIB_SERVER",
                    options->ca_cert_pem.empty() ? "; a TLS server needs --ca-cert)" : ")");
  }
  return line;
}

}  // namespace calib::calibctl
