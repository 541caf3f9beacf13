#include "server/auth.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace calib::server {
namespace {

using ::testing::HasSubstr;
using storage::Role;

TEST(AuthTest, TokensAreRandomAndOnlyTheirHashIsKept) {
  absl::StatusOr<NewToken> a = MakeToken(Role::kAdmin, "", "x");
  absl::StatusOr<NewToken> b = MakeToken(Role::kAdmin, "", "x");
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_NE(a->secret, b->secret);
  EXPECT_EQ(a->row.hash, HashSecret(a->secret));
  EXPECT_EQ(a->row.hash.size(), 64u);
  EXPECT_EQ(a->row.hash.find(a->secret), std::string::npos);
}

TEST(AuthTest, RobotTokensNeedARobotAndOnlyThey) {
  EXPECT_FALSE(MakeToken(Role::kRobot, "", "").ok());
  EXPECT_FALSE(MakeToken(Role::kReader, "hand-1", "").ok());
  EXPECT_TRUE(MakeToken(Role::kRobot, "hand-1", "").ok());
}

TEST(AuthTest, KnownSha256) {
  EXPECT_EQ(HashSecret("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
}

TEST(AuthTest, RoleMatrix) {
  Principal admin{"tok-a", Role::kAdmin, ""};
  Principal reader{"tok-r", Role::kReader, ""};
  Principal robot{"tok-h", Role::kRobot, "hand-1"};
  for (Action action : {Action::kReadRobot, Action::kManageRobots, Action::kWriteSession,
                        Action::kDeleteSession}) {
    EXPECT_TRUE(Authorize(admin, action, "hand-2").ok());
  }
  EXPECT_TRUE(Authorize(reader, Action::kReadRobot, "hand-2").ok());
  EXPECT_EQ(Authorize(reader, Action::kWriteSession, "hand-2").code(),
            absl::StatusCode::kPermissionDenied);
  EXPECT_TRUE(Authorize(robot, Action::kWriteSession, "hand-1").ok());
  EXPECT_TRUE(Authorize(robot, Action::kReadRobot, "hand-1").ok());
  absl::Status other = Authorize(robot, Action::kReadRobot, "hand-2");
  EXPECT_EQ(other.code(), absl::StatusCode::kPermissionDenied);
  EXPECT_THAT(other.message(), HasSubstr("robots/hand-2"));
  EXPECT_THAT(other.message(), HasSubstr("tok-h"));
  EXPECT_EQ(Authorize(robot, Action::kManageRobots, "hand-1").code(),
            absl::StatusCode::kPermissionDenied);
  EXPECT_EQ(Authorize(robot, Action::kDeleteSession, "hand-1").code(),
            absl::StatusCode::kPermissionDenied);
}

TEST(AuthTest, ParseRole) {
  EXPECT_EQ(*ParseRole("robot"), Role::kRobot);
  EXPECT_THAT(ParseRole("root").status().message(), HasSubstr("\"root\""));
}

}  // namespace
}  // namespace calib::server
