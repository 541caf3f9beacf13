#include "client/client.h"

#include <grpcpp/create_channel.h>
#include <grpcpp/security/credentials.h>
#include <grpcpp/support/channel_arguments.h>
#include <yaml-cpp/yaml.h>

#include <cstdlib>
#include <filesystem>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "formats/csv.h"

namespace calib::client {
namespace {

// Receive limit: ReadSamples returns whole stored batches (server limit
// 16 MiB), above gRPC's 4 MiB default.
constexpr int kMaxReceiveMessageBytes = 64 << 20;

// Adds the bearer token to the initial metadata of each call.
class BearerTokenInterceptor : public grpc::experimental::Interceptor {
 public:
  explicit BearerTokenInterceptor(const std::string* header) : header_(header) {}

  void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
    if (methods->QueryInterceptionHookPoint(
            grpc::experimental::InterceptionHookPoints::PRE_SEND_INITIAL_METADATA)) {
      methods->GetSendInitialMetadata()->emplace("authorization", *header_);
    }
    methods->Proceed();
  }

 private:
  const std::string* header_;
};

class BearerTokenInterceptorFactory : public grpc::experimental::ClientInterceptorFactoryInterface {
 public:
  explicit BearerTokenInterceptorFactory(const std::string& token)
      : header_(absl::StrCat("Bearer ", token)) {}

  grpc::experimental::Interceptor* CreateClientInterceptor(
      grpc::experimental::ClientRpcInfo* info) override {
    return new BearerTokenInterceptor(&header_);
  }

 private:
  // Owned by the factory, which the channel keeps for its lifetime.
  const std::string header_;
};

// Expands "~/" and makes a relative path relative to `base_dir`.
std::string ResolvePath(const std::string& path, const std::string& base_dir,
                        const EnvLookup& env) {
  if (absl::StartsWith(path, "~/")) {
    if (std::optional<std::string> home = env("HOME")) return *home + path.substr(1);
  }
  if (base_dir.empty() || std::filesystem::path(path).is_absolute()) return path;
  return (std::filesystem::path(base_dir) / path).string();
}

absl::StatusOr<std::string> ReadTokenFile(const std::string& path) {
  absl::StatusOr<std::string> contents = formats::ReadFileToString(path);
  if (!contents.ok()) return contents.status();
  return std::string(absl::StripAsciiWhitespace(*contents));
}

// The config file's settings (paths already resolved).
struct ConfigFileSettings {
  std::optional<std::string> server, token, token_file, ca_cert;
};

absl::StatusOr<ConfigFileSettings> LoadConfigFile(const std::string& path, bool must_exist,
                                                  const EnvLookup& env) {
  ConfigFileSettings settings;
  std::error_code error;
  if (!must_exist && !std::filesystem::exists(path, error)) return settings;
  absl::StatusOr<std::string> text = formats::ReadFileToString(path);
  if (!text.ok()) return text.status();
  YAML::Node root;
  try {
    root = YAML::Load(*text);
  } catch (const YAML::Exception& e) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ":", e.mark.line + 1, ":", e.mark.column + 1, ": ", e.msg));
  }
  if (root.IsNull()) return settings;
  if (!root.IsMap()) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": expected a mapping with keys server, token, token_file, ca_cert"));
  }
  const std::string base_dir = std::filesystem::path(path).parent_path().string();
  for (const auto& entry : root) {
    const std::string key = entry.first.Scalar();
    if (!entry.second.IsScalar()) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ":", entry.second.Mark().line + 1, ": '", key, "' must be a string"));
    }
    const std::string value = entry.second.Scalar();
    if (key == "server") {
      settings.server = value;
    } else if (key == "token") {
      settings.token = value;
    } else if (key == "token_file") {
      settings.token_file = ResolvePath(value, base_dir, env);
    } else if (key == "ca_cert") {
      settings.ca_cert = ResolvePath(value, base_dir, env);
    } else {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ":", entry.first.Mark().line + 1, ": unknown key '", key,
                       "' (known: server, token, token_file, ca_cert)"));
    }
  }
  return settings;
}

// The UTF-8 sequence at the start of `text`: its code point and length, or
// nullopt when the bytes there are not valid UTF-8.
std::optional<std::pair<char32_t, size_t>> DecodeUtf8(absl::string_view text) {
  const auto byte = [&](size_t i) { return static_cast<unsigned char>(text[i]); };
  const unsigned char lead = byte(0);
  size_t length = 0;
  char32_t code = 0;
  if (lead >= 0xC2 && lead <= 0xDF) {
    length = 2, code = lead & 0x1F;
  } else if (lead >= 0xE0 && lead <= 0xEF) {
    length = 3, code = lead & 0x0F;
  } else if (lead >= 0xF0 && lead <= 0xF4) {
    length = 4, code = lead & 0x07;
  } else {
    return std::nullopt;
  }
  if (text.size() < length) return std::nullopt;
  for (size_t i = 1; i < length; ++i) {
    if ((byte(i) & 0xC0) != 0x80) return std::nullopt;
    code = (code << 6) | (byte(i) & 0x3F);
  }
  // Overlong forms, surrogates and code points past U+10FFFF are not UTF-8.
  constexpr char32_t kMinForLength[] = {0, 0, 0x80, 0x800, 0x10000};
  if (code < kMinForLength[length] || (code >= 0xD800 && code <= 0xDFFF) || code > 0x10FFFF) {
    return std::nullopt;
  }
  return std::make_pair(code, length);
}

// "a tab (U+0009)", "'é' (U+00E9, not ASCII)": what a user sees in an error.
std::string DescribeCharacter(absl::string_view text) {
  const unsigned char c = static_cast<unsigned char>(text[0]);
  if (c < 0x80) {
    const std::string code = absl::StrFormat("U+%04X", c);
    switch (c) {
      case '\t':
        return absl::StrCat("a tab (", code, ")");
      case '\n':
        return absl::StrCat("a newline (", code, ")");
      case '\r':
        return absl::StrCat("a carriage return (", code, ")");
      case ' ':
        return absl::StrCat("a space (", code, ")");
      case 0x7F:
        return absl::StrCat("DEL (", code, ", a control character)");
      default:
        return absl::StrCat("a control character (", code, ")");
    }
  }
  if (std::optional<std::pair<char32_t, size_t>> decoded = DecodeUtf8(text)) {
    return absl::StrFormat("'%s' (U+%04X, not ASCII)", text.substr(0, decoded->second),
                           static_cast<uint32_t>(decoded->first));
  }
  return absl::StrFormat("the byte 0x%02X (not ASCII, not UTF-8)", c);
}

bool IsValidSegment(absl::string_view segment) {
  return !segment.empty() && !absl::StrContains(segment, '/');
}

}  // namespace

absl::Status ValidateToken(absl::string_view token, absl::string_view source) {
  constexpr absl::string_view kRule =
      "a token is visible ASCII (letters, digits, punctuation; no spaces or control "
      "characters), e.g. calib_ and 40 hex digits";
  if (token.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(source, ": the token is empty; ", kRule));
  }
  if (token.size() > kMaxTokenBytes) {
    return absl::InvalidArgumentError(
        absl::StrCat(source, ": the token is ", token.size(), " bytes; at most ", kMaxTokenBytes));
  }
  // Everything before the first bad byte is ASCII, so its byte position is
  // also its character position.
  for (size_t i = 0; i < token.size(); ++i) {
    const unsigned char c = static_cast<unsigned char>(token[i]);
    if (c > 0x20 && c < 0x7F) continue;
    return absl::InvalidArgumentError(
        absl::StrCat(source, ": character ", i + 1, " of the token is ",
                     DescribeCharacter(token.substr(i)), "; ", kRule));
  }
  return absl::OkStatus();
}

std::optional<std::string> SystemEnv(const std::string& name) {
  const char* value = std::getenv(name.c_str());
  if (value == nullptr) return std::nullopt;
  return std::string(value);
}

std::string ConfigFilePath(const EnvLookup& env) {
  if (std::optional<std::string> path = env("CALIB_CONFIG"); path && !path->empty()) return *path;
  if (std::optional<std::string> xdg = env("XDG_CONFIG_HOME"); xdg && !xdg->empty()) {
    return *xdg + "/calib/calibctl.yaml";
  }
  return env("HOME").value_or("") + "/.config/calib/calibctl.yaml";
}

absl::StatusOr<ConnectionOptions> ResolveConnectionOptions(const ConnectionFlags& flags,
                                                           const EnvLookup& env) {
  std::optional<std::string> explicit_config = env("CALIB_CONFIG");
  const bool config_required = explicit_config.has_value() && !explicit_config->empty();
  absl::StatusOr<ConfigFileSettings> config =
      LoadConfigFile(ConfigFilePath(env), config_required, env);
  if (!config.ok()) return config.status();
  auto from_env = [&](const char* name) -> std::optional<std::string> {
    std::optional<std::string> value = env(name);
    if (value && value->empty()) return std::nullopt;
    return value;
  };

  ConnectionOptions options;
  // Server: flag, environment, config file, default.
  if (!flags.server.empty()) {
    options.server = flags.server;
  } else if (std::optional<std::string> server = from_env("CALIB_SERVER")) {
    options.server = *server;
  } else if (config->server) {
    options.server = *config->server;
  }

  // Token: the first source that is set wins; a token file that is named but
  // unreadable is an error rather than a silent fall-through.
  std::optional<std::string> token_file;
  if (flags.no_token) {
    // Nothing: calls go without authorization metadata.
  } else if (flags.token.has_value()) {
    options.token = *flags.token;
    options.token_source = "--token";
  } else if (!flags.token_file.empty()) {
    token_file = flags.token_file;
    options.token_source = "--token-file " + flags.token_file;
  } else if (std::optional<std::string> token = from_env("CALIB_TOKEN")) {
    options.token = *token;
    options.token_source = "$CALIB_TOKEN";
  } else if (std::optional<std::string> file = from_env("CALIB_TOKEN_FILE")) {
    token_file = *file;
    options.token_source = "$CALIB_TOKEN_FILE " + *file;
  } else if (config->token) {
    options.token = *config->token;
    options.token_source = "token in " + ConfigFilePath(env);
  } else if (config->token_file) {
    token_file = *config->token_file;
    options.token_source = "token_file " + *config->token_file;
  }
  if (token_file) {
    absl::StatusOr<std::string> token = ReadTokenFile(*token_file);
    if (!token.ok()) return token.status();
    options.token = *std::move(token);
  }
  options.token = std::string(absl::StripAsciiWhitespace(options.token));
  if (!options.token_source.empty()) {
    if (absl::Status valid = ValidateToken(options.token, options.token_source); !valid.ok()) {
      return valid;
    }
  }

  // TLS root certificate.
  std::optional<std::string> ca_cert;
  if (!flags.ca_cert.empty()) {
    ca_cert = flags.ca_cert;
  } else if (std::optional<std::string> file = from_env("CALIB_CA_CERT")) {
    ca_cert = *file;
  } else {
    ca_cert = config->ca_cert;
  }
  if (ca_cert) {
    absl::StatusOr<std::string> pem = formats::ReadFileToString(*ca_cert);
    if (!pem.ok()) return pem.status();
    if (pem->empty())
      return absl::InvalidArgumentError(absl::StrCat("CA file ", *ca_cert, " is empty"));
    options.ca_cert_pem = *std::move(pem);
  }
  return options;
}

std::vector<std::unique_ptr<grpc::experimental::ClientInterceptorFactoryInterface>>
BearerTokenInterceptors(const std::string& token) {
  std::vector<std::unique_ptr<grpc::experimental::ClientInterceptorFactoryInterface>> factories;
  if (!token.empty()) factories.push_back(std::make_unique<BearerTokenInterceptorFactory>(token));
  return factories;
}

std::shared_ptr<grpc::Channel> CreateChannel(const ConnectionOptions& options) {
  std::shared_ptr<grpc::ChannelCredentials> credentials;
  if (options.ca_cert_pem.empty()) {
    credentials = grpc::InsecureChannelCredentials();
  } else {
    grpc::SslCredentialsOptions ssl;
    ssl.pem_root_certs = options.ca_cert_pem;
    credentials = grpc::SslCredentials(ssl);
  }
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(kMaxReceiveMessageBytes);
  args.SetMaxSendMessageSize(kMaxReceiveMessageBytes);
  return grpc::experimental::CreateCustomChannelWithInterceptors(
      options.server, credentials, args, BearerTokenInterceptors(options.token));
}

Connection::Connection(std::shared_ptr<grpc::Channel> channel)
    : channel_(std::move(channel)),
      calib_(calib::v1::CalibService::NewStub(channel_)),
      health_(grpc::health::v1::Health::NewStub(channel_)) {}

absl::StatusOr<std::unique_ptr<Connection>> Connection::Open(const ConnectionOptions& options) {
  if (options.server.empty()) return absl::InvalidArgumentError("no server address");
  return std::make_unique<Connection>(CreateChannel(options));
}

void SetTimeout(grpc::ClientContext* context, absl::Duration timeout) {
  context->set_deadline(absl::ToChronoTime(absl::Now() + timeout));
}

absl::Status ToAbslStatus(const grpc::Status& status) {
  return absl::Status(static_cast<absl::StatusCode>(status.error_code()), status.error_message());
}

absl::StatusOr<std::string> RobotName(absl::string_view text) {
  absl::string_view id = text;
  absl::ConsumePrefix(&id, "robots/");
  if (!IsValidSegment(id)) {
    return absl::InvalidArgumentError(
        absl::StrCat("robot '", text, "': expected ROBOT or robots/ROBOT, e.g. hand-1"));
  }
  return absl::StrCat("robots/", id);
}

absl::StatusOr<std::string> SessionName(absl::string_view text) {
  std::vector<absl::string_view> parts = absl::StrSplit(text, '/');
  // robots/R/sessions/S, or R/S.
  if (parts.size() == 4 && parts[0] == "robots" && parts[2] == "sessions" &&
      IsValidSegment(parts[1]) && IsValidSegment(parts[3])) {
    return std::string(text);
  }
  if (parts.size() == 2 && IsValidSegment(parts[0]) && IsValidSegment(parts[1])) {
    return absl::StrCat("robots/", parts[0], "/sessions/", parts[1]);
  }
  return absl::InvalidArgumentError(
      absl::StrCat("session '", text,
                   "': expected ROBOT/SESSION or robots/ROBOT/sessions/SESSION, e.g. hand-1/s1"));
}

std::string ParentOfSession(absl::string_view session_name) {
  size_t pos = session_name.find("/sessions/");
  return std::string(session_name.substr(0, pos));
}

}  // namespace calib::client
