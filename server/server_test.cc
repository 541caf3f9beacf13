#include "server/server.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace calib::server {
namespace {

using ::testing::HasSubstr;

absl::Status ValidateListen(const std::string& listen) {
  ServerOptions options;
  options.db_path = "unused.db";
  options.listen = listen;
  return options.Validate();
}

// Without TLS, only loopback may listen; the host is parsed, not matched by
// prefix.
TEST(ServerOptionsTest, OnlyLoopbackAddressesListenWithoutTls) {
  for (const char* loopback : {"127.0.0.1:0", "127.1.2.3:50051", "localhost:50051", "[::1]:0",
                               "[::ffff:127.0.0.1]:0"}) {
    EXPECT_TRUE(ValidateListen(loopback).ok()) << loopback << ": " << ValidateListen(loopback);
  }
  for (const char* remote :
       {"127.0.0.1.nip.io:50051", "127.evil.example:1", "localhost.example:1", "0.0.0.0:50051",
        "[::]:0", "10.0.0.1:1", "[::ffff:10.0.0.1]:0", "[::2]:0", "127.0.0.1x:1", ":50051"}) {
    absl::Status status = ValidateListen(remote);
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << remote;
    EXPECT_THAT(status.message(), HasSubstr("not a loopback address")) << remote;
  }
  ServerOptions insecure;
  insecure.db_path = "unused.db";
  insecure.listen = "127.0.0.1.nip.io:50051";
  insecure.allow_insecure_remote = true;
  EXPECT_TRUE(insecure.Validate().ok());
}

}  // namespace
}  // namespace calib::server
