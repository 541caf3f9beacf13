#include "server/resource_names.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"

namespace calib::server {
namespace {

using ::testing::HasSubstr;

TEST(ResourceNamesTest, ParsesRobotAndSessionNames) {
  absl::StatusOr<std::string> robot = ParseRobotName("robots/hand-1", "name");
  ASSERT_TRUE(robot.ok()) << robot.status();
  EXPECT_EQ(*robot, "hand-1");
  absl::StatusOr<SessionName> session = ParseSessionName("robots/hand-1/sessions/s2", "name");
  ASSERT_TRUE(session.ok()) << session.status();
  EXPECT_EQ(session->robot_id, "hand-1");
  EXPECT_EQ(session->session_id, "s2");
  EXPECT_EQ(SessionResourceName("hand-1", "s2"), "robots/hand-1/sessions/s2");
}

TEST(ResourceNamesTest, RejectsMalformedNamesNamingTheField) {
  for (const char* bad : {"", "robots", "robots/", "hand-1", "robots/Hand", "robots/a/b",
                          "robots/-a", "robots/a-", "robots/a_b"}) {
    absl::StatusOr<std::string> robot = ParseRobotName(bad, "parent");
    ASSERT_FALSE(robot.ok()) << bad;
    EXPECT_EQ(robot.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(robot.status().message(), HasSubstr("parent")) << bad;
  }
  EXPECT_FALSE(ParseSessionName("robots/a/session/b", "name").ok());
  EXPECT_FALSE(ParseSessionName("robots/a/sessions/", "name").ok());
  EXPECT_FALSE(ValidateId(std::string(64, 'a'), "robot_id").ok());
  EXPECT_TRUE(ValidateId(std::string(63, 'a'), "robot_id").ok());
}

TEST(ResourceNamesTest, PageTokensRoundTripAndRejectForgeries) {
  absl::StatusOr<std::string> decoded = DecodePageToken(EncodePageToken("hand-7"));
  ASSERT_TRUE(decoded.ok());
  EXPECT_EQ(*decoded, "hand-7");
  EXPECT_EQ(*DecodePageToken(""), "");
  absl::StatusOr<std::string> forged = DecodePageToken("hand-7");
  EXPECT_EQ(forged.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(forged.status().message(), HasSubstr("page_token"));
}

TEST(ResourceNamesTest, PageSizeDefaultsAndCaps) {
  EXPECT_EQ(*NormalizePageSize(0), 50);
  EXPECT_EQ(*NormalizePageSize(7), 7);
  EXPECT_EQ(*NormalizePageSize(5000), 1000);
  EXPECT_FALSE(NormalizePageSize(-1).ok());
}

// A page holds page.size rows; the extra fetched row only yields the token.
TEST(ResourceNamesTest, AddPageStopsAtTheSizeAndTokensTheLastRow) {
  struct Row {
    std::string id;
  };
  absl::StatusOr<PageRequest> page = ParsePageRequest(2, EncodePageToken("a"));
  ASSERT_TRUE(page.ok());
  EXPECT_EQ(page->size, 2);
  EXPECT_EQ(page->after_id, "a");
  std::vector<std::string> added;
  auto add = [&](const Row& r) {
    added.push_back(r.id);
    return absl::OkStatus();
  };
  absl::StatusOr<std::string> next = AddPage(std::vector<Row>{{"b"}, {"c"}, {"d"}}, *page, add);
  ASSERT_TRUE(next.ok());
  EXPECT_EQ(added, (std::vector<std::string>{"b", "c"}));
  EXPECT_EQ(*DecodePageToken(*next), "c");
  EXPECT_EQ(*AddPage(std::vector<Row>{{"e"}}, *page, add), "");
  EXPECT_FALSE(ParsePageRequest(-1, "").ok());
  EXPECT_FALSE(AddPage(std::vector<Row>{{"f"}}, *page, [](const Row&) {
                 return absl::InternalError("x");
               }).ok());
}

TEST(ResourceNamesTest, QuoteForErrorCapsLongStringsAtACharacterBoundary) {
  EXPECT_EQ(QuoteForError("hand-1"), "\"hand-1\"");
  EXPECT_EQ(QuoteForError("a\nb"), "\"a\\nb\"");
  EXPECT_EQ(QuoteForError(std::string(8000, 'a')),
            absl::StrCat("\"", std::string(kMaxEchoedBytes, 'a'), "\"... (8000 bytes)"));
  // 63 ASCII bytes then 'é' (2 bytes) straddling the 64-byte cut: the cut
  // backs off to before the 'é' instead of keeping half of it.
  const std::string straddling = std::string(63, 'a') + "\xc3\xa9" + std::string(100, 'b');
  EXPECT_EQ(QuoteForError(straddling),
            absl::StrCat("\"", std::string(63, 'a'), "\"... (", straddling.size(), " bytes)"));
  // A 4-byte character at the cut.
  const std::string emoji = std::string(62, 'a') + "\xf0\x9f\x98\x80" + "zz";
  EXPECT_EQ(QuoteForError(emoji),
            absl::StrCat("\"", std::string(62, 'a'), "\"... (", emoji.size(), " bytes)"));
}

TEST(ResourceNamesTest, ErrorsEchoAtMostACappedId) {
  const std::string huge(8000, 'x');
  for (absl::Status status :
       {ValidateId(huge, "robot_id"), ParseRobotName("robots/" + huge, "name").status(),
        ParseSessionName(huge, "name").status(), ParseCalibrationName(huge, "name").status(),
        DecodePageToken(huge).status()}) {
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
    EXPECT_LT(status.message().size(), 300u) << status.message().substr(0, 300);
    EXPECT_THAT(status.message(), HasSubstr(" bytes)"));
  }
}

TEST(ResourceNamesTest, ABadUtf8CharacterIsNamedWhole) {
  absl::Status status = ValidateId("h\xc3\xa4nd", "robot_id");
  EXPECT_THAT(status.message(), HasSubstr("contains \"\xc3\xa4\" at byte 1")) << status;
}

TEST(ResourceNamesTest, GeneratedIdsAreValidAndDistinct) {
  std::string a = GenerateId("robot"), b = GenerateId("robot");
  EXPECT_TRUE(ValidateId(a, "id").ok()) << a;
  EXPECT_NE(a, b);
}

}  // namespace
}  // namespace calib::server
