#include "client/client.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <utility>
#include <vector>

namespace calib::client {
namespace {

using ::testing::HasSubstr;

ConnectionFlags TokenFile(const std::string& path) {
  ConnectionFlags flags;
  flags.token_file = path;
  return flags;
}

// A fake environment, and a scratch directory as $HOME.
class ConnectionOptionsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    home_ = std::filesystem::path(::testing::TempDir()) /
            ::testing::UnitTest::GetInstance()->current_test_info()->name();
    std::filesystem::remove_all(home_);
    std::filesystem::create_directories(home_ / ".config/calib");
    env_["HOME"] = home_.string();
  }
  void TearDown() override { std::filesystem::remove_all(home_); }

  EnvLookup Env() const {
    return [this](const std::string& name) -> std::optional<std::string> {
      auto it = env_.find(name);
      if (it == env_.end()) return std::nullopt;
      return it->second;
    };
  }

  std::string WriteFile(const std::string& relative, const std::string& contents) {
    std::filesystem::path path = home_ / relative;
    std::ofstream(path) << contents;
    return path.string();
  }

  void WriteConfig(const std::string& yaml) { WriteFile(".config/calib/calibctl.yaml", yaml); }

  std::filesystem::path home_;
  std::map<std::string, std::string> env_;
};

TEST_F(ConnectionOptionsTest, DefaultsWithoutAnything) {
  absl::StatusOr<ConnectionOptions> options = ResolveConnectionOptions({}, Env());
  ASSERT_TRUE(options.ok()) << options.status();
  EXPECT_EQ(options->server, "localhost:50051");
  EXPECT_EQ(options->token, "");
  EXPECT_EQ(options->ca_cert_pem, "");
}

TEST_F(ConnectionOptionsTest, FlagsBeatEnvironmentBeatsConfig) {
  WriteConfig("server: config-host:1\ntoken: config-token\n");
  absl::StatusOr<ConnectionOptions> options = ResolveConnectionOptions({}, Env());
  ASSERT_TRUE(options.ok()) << options.status();
  EXPECT_EQ(options->server, "config-host:1");
  EXPECT_EQ(options->token, "config-token");

  env_["CALIB_SERVER"] = "env-host:2";
  env_["CALIB_TOKEN"] = "env-token";
  options = ResolveConnectionOptions({}, Env());
  EXPECT_EQ(options->server, "env-host:2");
  EXPECT_EQ(options->token, "env-token");
  EXPECT_EQ(options->token_source, "$CALIB_TOKEN");

  ConnectionFlags flags;
  flags.server = "flag-host:3";
  flags.token = "flag-token";
  options = ResolveConnectionOptions(flags, Env());
  EXPECT_EQ(options->server, "flag-host:3");
  EXPECT_EQ(options->token, "flag-token");
}

TEST_F(ConnectionOptionsTest, TokenFileFlagBeatsEnvironmentToken) {
  env_["CALIB_TOKEN"] = "env-token";
  const std::string file = WriteFile("robot.token", "  file-token\n");
  absl::StatusOr<ConnectionOptions> options = ResolveConnectionOptions(TokenFile(file), Env());
  ASSERT_TRUE(options.ok()) << options.status();
  EXPECT_EQ(options->token, "file-token");
  EXPECT_EQ(options->token_source, "--token-file " + file);
}

TEST_F(ConnectionOptionsTest, ConfigTokenFileIsRelativeToConfig) {
  WriteFile(".config/calib/admin.token", "secret\n");
  WriteConfig("token_file: admin.token\n");
  absl::StatusOr<ConnectionOptions> options = ResolveConnectionOptions({}, Env());
  ASSERT_TRUE(options.ok()) << options.status();
  EXPECT_EQ(options->token, "secret");

  WriteConfig("token_file: ~/.config/calib/admin.token\n");
  options = ResolveConnectionOptions({}, Env());
  ASSERT_TRUE(options.ok()) << options.status();
  EXPECT_EQ(options->token, "secret");
}

TEST_F(ConnectionOptionsTest, EnvTokenFile) {
  env_["CALIB_TOKEN_FILE"] = WriteFile("t", "tok");
  EXPECT_EQ(ResolveConnectionOptions({}, Env())->token, "tok");
}

TEST_F(ConnectionOptionsTest, UnreadableOrEmptyTokenFileIsAnError) {
  absl::StatusOr<ConnectionOptions> options =
      ResolveConnectionOptions(TokenFile((home_ / "missing").string()), Env());
  ASSERT_FALSE(options.ok());
  EXPECT_EQ(options.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(options.status().message()), HasSubstr("missing"));

  options = ResolveConnectionOptions(TokenFile(WriteFile("empty", "\n")), Env());
  ASSERT_FALSE(options.ok());
  EXPECT_THAT(std::string(options.status().message()), HasSubstr("is empty"));
}

// Each character class gRPC would abort on is named with its position.
TEST(ValidateTokenTest, NamesTheFirstBadCharacterAndItsPosition) {
  EXPECT_TRUE(ValidateToken("calib_0123456789abcdef0123456789abcdef01234567", "--token").ok());
  EXPECT_TRUE(ValidateToken("a.b-c_d~e+f/g=", "--token").ok());
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"tok\tx", "character 4 of the token is a tab (U+0009)"},
      {"tok\nx", "character 4 of the token is a newline (U+000A)"},
      {"tok\rx", "character 4 of the token is a carriage return (U+000D)"},
      {"tok x", "character 4 of the token is a space (U+0020)"},
      {"tok\x7f", "character 4 of the token is DEL (U+007F, a control character)"},
      {std::string("t\0k", 3), "character 2 of the token is a control character (U+0000)"},
      {"tok\x01", "character 4 of the token is a control character (U+0001)"},
      {"t\xe2\x82\xac", "character 2 of the token is '\xe2\x82\xac' (U+20AC, not ASCII)"},
      {"tok\xc3\xa9", "character 4 of the token is '\xc3\xa9' (U+00E9, not ASCII)"},
      {"tok\xc3", "character 4 of the token is the byte 0xC3 (not ASCII, not UTF-8)"},
      {"", "the token is empty"},
  };
  for (const auto& [token, message] : cases) {
    absl::Status status = ValidateToken(token, "$CALIB_TOKEN");
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << token;
    EXPECT_THAT(std::string(status.message()), HasSubstr("$CALIB_TOKEN: " + message)) << token;
  }
  // A valid prefix and one byte too many.
  EXPECT_THAT(std::string(ValidateToken(std::string(kMaxTokenBytes + 1, 'a'), "x").message()),
              HasSubstr("at most 4096"));
}

TEST_F(ConnectionOptionsTest, EverySourceOfATokenIsValidated) {
  ConnectionFlags flags;
  flags.token = "tok\xc3\xa9";
  absl::StatusOr<ConnectionOptions> options = ResolveConnectionOptions(flags, Env());
  EXPECT_THAT(options.status().message(), HasSubstr("--token: character 4"));
  // Given but empty (`--token ""`) is an error, not "no token".
  flags.token = "";
  options = ResolveConnectionOptions(flags, Env());
  EXPECT_THAT(options.status().message(), HasSubstr("--token: the token is empty"));

  env_["CALIB_TOKEN"] = "a\tb";
  EXPECT_THAT(ResolveConnectionOptions({}, Env()).status().message(),
              HasSubstr("$CALIB_TOKEN: character 2 of the token is a tab"));
  // Surrounding whitespace (a file's CRLF) is stripped; an inner line is not.
  const std::string file = WriteFile("t", "calib_x\r\nexit code: 0\r\n");
  options = ResolveConnectionOptions(TokenFile(file), Env());
  EXPECT_THAT(
      options.status().message(),
      HasSubstr("--token-file " + file + ": character 8 of the token is a carriage return"));
  EXPECT_EQ(ResolveConnectionOptions(TokenFile(WriteFile("u", "calib_x\r\n")), Env())->token,
            "calib_x");
  WriteConfig("token: \"a\\u00e9\"\n");
  env_.erase("CALIB_TOKEN");
  EXPECT_THAT(ResolveConnectionOptions({}, Env()).status().message(),
              HasSubstr("character 2 of the token is '\xc3\xa9'"));
  // No token at all is still fine (calls go without one).
  WriteConfig("");
  EXPECT_TRUE(ResolveConnectionOptions({}, Env()).ok());
}

TEST_F(ConnectionOptionsTest, CaCertSelectsTls) {
  const std::string pem = WriteFile("ca.pem", "-----BEGIN CERTIFICATE-----\n");
  WriteConfig("ca_cert: " + pem + "\n");
  absl::StatusOr<ConnectionOptions> options = ResolveConnectionOptions({}, Env());
  ASSERT_TRUE(options.ok()) << options.status();
  EXPECT_EQ(options->ca_cert_pem, "-----BEGIN CERTIFICATE-----\n");
}

TEST_F(ConnectionOptionsTest, BadConfigFiles) {
  WriteConfig("tokn: x\n");
  absl::StatusOr<ConnectionOptions> options = ResolveConnectionOptions({}, Env());
  ASSERT_FALSE(options.ok());
  EXPECT_THAT(std::string(options.status().message()),
              HasSubstr("calibctl.yaml:1: unknown key 'tokn' (known: server, token, "
                        "token_file, ca_cert)"));

  WriteConfig("- a\n");
  EXPECT_FALSE(ResolveConnectionOptions({}, Env()).ok());

  WriteConfig("server: [a\n");
  EXPECT_FALSE(ResolveConnectionOptions({}, Env()).ok());
}

TEST_F(ConnectionOptionsTest, ExplicitConfigPathMustExist) {
  env_["CALIB_CONFIG"] = (home_ / "nope.yaml").string();
  EXPECT_EQ(ResolveConnectionOptions({}, Env()).status().code(), absl::StatusCode::kNotFound);
  env_["CALIB_CONFIG"] = WriteFile("other.yaml", "server: other:9\n");
  EXPECT_EQ(ResolveConnectionOptions({}, Env())->server, "other:9");
}

TEST_F(ConnectionOptionsTest, ConfigPathFollowsXdg) {
  EXPECT_EQ(ConfigFilePath(Env()), (home_ / ".config/calib/calibctl.yaml").string());
  env_["XDG_CONFIG_HOME"] = "/xdg";
  EXPECT_EQ(ConfigFilePath(Env()), "/xdg/calib/calibctl.yaml");
}

TEST(ResourceNameTest, RobotNames) {
  EXPECT_EQ(*RobotName("hand-1"), "robots/hand-1");
  EXPECT_EQ(*RobotName("robots/hand-1"), "robots/hand-1");
  for (const char* bad : {"", "robots/", "a/b", "robots/a/b"}) {
    absl::StatusOr<std::string> name = RobotName(bad);
    EXPECT_EQ(name.status().code(), absl::StatusCode::kInvalidArgument) << bad;
  }
}

TEST(ResourceNameTest, SessionNames) {
  EXPECT_EQ(*SessionName("hand-1/s1"), "robots/hand-1/sessions/s1");
  EXPECT_EQ(*SessionName("robots/hand-1/sessions/s1"), "robots/hand-1/sessions/s1");
  for (const char* bad :
       {"", "hand-1", "hand-1/", "/s1", "a/b/c", "robots/a/session/b", "robots/a/sessions/"}) {
    EXPECT_EQ(SessionName(bad).status().code(), absl::StatusCode::kInvalidArgument) << bad;
  }
  EXPECT_EQ(ParentOfSession("robots/hand-1/sessions/s1"), "robots/hand-1");
}

TEST(StatusTest, KeepsCodeAndMessage) {
  absl::Status status = ToAbslStatus(grpc::Status(grpc::StatusCode::NOT_FOUND, "robot 'x'"));
  EXPECT_EQ(status.code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(status.message(), "robot 'x'");
  EXPECT_TRUE(ToAbslStatus(grpc::Status::OK).ok());
}

}  // namespace
}  // namespace calib::client
