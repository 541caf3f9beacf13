// The calib client library: where the server is, how to authenticate, and a
// channel whose every call carries the bearer token.
//
// Connection settings come from, highest priority first:
//   server:  --server, $CALIB_SERVER, config `server`, "localhost:50051"
//   token:   --token, --token-file, $CALIB_TOKEN, $CALIB_TOKEN_FILE,
//            config `token`, config `token_file`   (none: calls go without one)
//   ca_cert: --ca-cert, $CALIB_CA_CERT, config `ca_cert` (set: TLS with that
//            PEM root certificate; unset: plaintext)
// Flags beat the environment, which beats the config file. The config file is
// $CALIB_CONFIG when set (it must then exist), else
// $XDG_CONFIG_HOME/calib/calibctl.yaml or ~/.config/calib/calibctl.yaml (may
// be absent), a YAML mapping with the keys server, token, token_file and
// ca_cert; relative paths in it are relative to its directory, "~/" is
// expanded. Token files hold the token, surrounding whitespace is ignored.
// A token is checked before any call is made (ValidateToken): gRPC aborts
// the process on a header value it cannot send, so a bad character has to
// be caught here, named, and returned as an error.
//
// Example:
//   absl::StatusOr<ConnectionOptions> options = ResolveConnectionOptions(flags);
//   if (!options.ok()) return options.status();
//   absl::StatusOr<std::unique_ptr<Connection>> connection = Connection::Open(*options);
//   if (!connection.ok()) return connection.status();
//   grpc::ClientContext context;
//   SetTimeout(&context, absl::Seconds(30));
//   calib::v1::Robot robot;
//   calib::v1::GetRobotRequest request;
//   request.set_name("robots/hand-1");
//   absl::Status status = ToAbslStatus((*connection)->calib().GetRobot(&context, request, &robot));
#ifndef CALIB_CLIENT_CLIENT_H_
#define CALIB_CLIENT_CLIENT_H_

#include <grpcpp/channel.h>
#include <grpcpp/client_context.h>
#include <grpcpp/support/client_interceptor.h>
#include <grpcpp/support/status.h>

#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/time/time.h"
#include "calib/v1/calib_service.grpc.pb.h"
#include "grpc_health/v1/health.grpc.pb.h"

namespace calib::client {

inline constexpr char kDefaultServer[] = "localhost:50051";

// What the command line said; empty means "not given".
struct ConnectionFlags {
  std::string server;
  // Unset: not given; set to "" (`--token ""`): given empty, an error.
  std::optional<std::string> token;
  std::string token_file;
  std::string ca_cert;
  // Skip the token sources entirely (health checks need none, and should not
  // fail over an unreadable token file).
  bool no_token = false;
};

// The resolved settings.
struct ConnectionOptions {
  std::string server = kDefaultServer;
  // Empty: calls carry no authorization metadata.
  std::string token;
  // Where the token came from, for messages ("--token-file /x", "$CALIB_TOKEN").
  std::string token_source;
  // PEM root certificate; non-empty selects TLS.
  std::string ca_cert_pem;
};

// Looks up an environment variable; nullopt when unset.
using EnvLookup = std::function<std::optional<std::string>(const std::string& name)>;

// The process environment (std::getenv).
std::optional<std::string> SystemEnv(const std::string& name);

// Resolves the settings by the precedence above. Fails (naming the file) when
// a token file, CA file or an explicit config file cannot be read, or the
// config file is not a mapping of the known keys; fails with
// ValidateToken's error when the chosen token cannot be sent.
absl::StatusOr<ConnectionOptions> ResolveConnectionOptions(const ConnectionFlags& flags,
                                                           const EnvLookup& env = SystemEnv);

// Checks that `token` (surrounding whitespace already stripped) can be sent
// as "authorization: Bearer <token>": 1 to kMaxTokenBytes visible ASCII
// characters (0x21-0x7E). gRPC accepts only printable ASCII in a header
// value and aborts on anything else; a space would split the bearer token
// (RFC 6750). calibd's tokens are "calib_" + 40 hex digits. On failure:
// INVALID_ARGUMENT naming `source` ("--token", "$CALIB_TOKEN", "--token-file
// /x"), the first bad character, its position (1-based) and
// the rule, e.g.
//   --token: character 5 of the token is 'é' (U+00E9, not ASCII); a token is
//   visible ASCII (letters, digits, punctuation; no spaces or control
//   characters), e.g. calib_ and 40 hex digits
inline constexpr size_t kMaxTokenBytes = 4096;
absl::Status ValidateToken(absl::string_view token, absl::string_view source);

// The config file path ResolveConnectionOptions reads (it may not exist).
std::string ConfigFilePath(const EnvLookup& env = SystemEnv);

// Interceptor factories that add "authorization: Bearer <token>" to every
// call's initial metadata (none when `token` is empty). Interceptors, unlike
// call credentials, also work on plaintext channels (local servers, tests).
std::vector<std::unique_ptr<grpc::experimental::ClientInterceptorFactoryInterface>>
BearerTokenInterceptors(const std::string& token);

// A channel to the server with the token attached to every call and message
// size limits large enough for the server's 16 MiB batches.
std::shared_ptr<grpc::Channel> CreateChannel(const ConnectionOptions& options);

// A channel plus the stubs over it.
class Connection {
 public:
  explicit Connection(std::shared_ptr<grpc::Channel> channel);

  // Creates the channel (lazily connected: errors show on the first call).
  static absl::StatusOr<std::unique_ptr<Connection>> Open(const ConnectionOptions& options);

  calib::v1::CalibService::Stub& calib() { return *calib_; }
  grpc::health::v1::Health::Stub& health() { return *health_; }
  const std::shared_ptr<grpc::Channel>& channel() const { return channel_; }

 private:
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<calib::v1::CalibService::Stub> calib_;
  std::unique_ptr<grpc::health::v1::Health::Stub> health_;
};

// Sets a deadline `timeout` from now.
void SetTimeout(grpc::ClientContext* context, absl::Duration timeout);

// gRPC and absl share status codes; these convert without loss.
absl::Status ToAbslStatus(const grpc::Status& status);

// Resource names. Each accepts the full name or the short form:
//   RobotName("hand-1") == RobotName("robots/hand-1") == "robots/hand-1"
//   SessionName("hand-1/s1") == SessionName("robots/hand-1/sessions/s1")
//       == "robots/hand-1/sessions/s1"
// and fails with INVALID_ARGUMENT on anything else (empty segments, extra
// slashes). Segment characters are checked by the server.
absl::StatusOr<std::string> RobotName(absl::string_view text);
absl::StatusOr<std::string> SessionName(absl::string_view text);
// "robots/hand-1/sessions/s1" -> "robots/hand-1".
std::string ParentOfSession(absl::string_view session_name);

}  // namespace calib::client

#endif  // CALIB_CLIENT_CLIENT_H_
