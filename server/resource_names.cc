#include "server/resource_names.h"

#include <random>

#include "absl/strings/escaping.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"

namespace calib::server {
namespace {
constexpr absl::string_view kPageTokenPrefix = "after:";

bool IsUtf8Continuation(char c) { return (static_cast<unsigned char>(c) & 0xC0) == 0x80; }
}  // namespace

std::string QuoteForError(absl::string_view value) {
  if (value.size() <= kMaxEchoedBytes) {
    return absl::StrCat("\"", absl::Utf8SafeCEscape(value), "\"");
  }
  // Back off to the start of the character the cut would split (at most 3
  // continuation bytes; invalid UTF-8 is cut where it falls).
  size_t cut = kMaxEchoedBytes;
  for (int i = 0; i < 3 && cut > 0 && IsUtf8Continuation(value[cut]); ++i) --cut;
  return absl::StrCat("\"", absl::Utf8SafeCEscape(value.substr(0, cut)), "\"... (", value.size(),
                      " bytes)");
}

absl::Status ValidateId(absl::string_view id, absl::string_view field) {
  if (id.empty() || id.size() > 63) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s: %s has %d characters; must have 1 to 63", field, QuoteForError(id),
                        id.size()));
  }
  if (id.front() < 'a' || id.front() > 'z') {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s: %s must start with a lowercase letter", field, QuoteForError(id)));
  }
  for (size_t i = 0; i < id.size(); ++i) {
    const char c = id[i];
    bool ok = (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '-';
    if (!ok) {
      // Name the whole character, not the first byte of a UTF-8 sequence.
      size_t end = i + 1;
      while (end < id.size() && end < i + 4 && IsUtf8Continuation(id[end])) ++end;
      return absl::InvalidArgumentError(absl::StrFormat(
          "%s: %s contains %s at byte %d; only lowercase letters, digits and '-' are allowed",
          field, QuoteForError(id), QuoteForError(id.substr(i, end - i)), i));
    }
  }
  if (id.back() == '-') {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s: %s must not end with '-'", field, QuoteForError(id)));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::string> ParseRobotName(absl::string_view name, absl::string_view field) {
  std::vector<absl::string_view> parts = absl::StrSplit(name, '/');
  if (parts.size() != 2 || parts[0] != "robots") {
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s: %s is not a robot name; expected \"robots/{robot}\"", field, QuoteForError(name)));
  }
  if (absl::Status s = ValidateId(parts[1], field); !s.ok()) return s;
  return std::string(parts[1]);
}

absl::StatusOr<SessionName> ParseSessionName(absl::string_view name, absl::string_view field) {
  std::vector<absl::string_view> parts = absl::StrSplit(name, '/');
  if (parts.size() != 4 || parts[0] != "robots" || parts[2] != "sessions") {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s: %s is not a session name; expected "
                        "\"robots/{robot}/sessions/{session}\"",
                        field, QuoteForError(name)));
  }
  if (absl::Status s = ValidateId(parts[1], field); !s.ok()) return s;
  if (absl::Status s = ValidateId(parts[3], field); !s.ok()) return s;
  return SessionName{std::string(parts[1]), std::string(parts[3])};
}

absl::StatusOr<CalibrationName> ParseCalibrationName(absl::string_view name,
                                                     absl::string_view field) {
  std::vector<absl::string_view> parts = absl::StrSplit(name, '/');
  if (parts.size() != 4 || parts[0] != "robots" || parts[2] != "calibrations") {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s: %s is not a calibration name; expected "
                        "\"robots/{robot}/calibrations/{calibration}\"",
                        field, QuoteForError(name)));
  }
  if (absl::Status s = ValidateId(parts[1], field); !s.ok()) return s;
  if (absl::Status s = ValidateId(parts[3], field); !s.ok()) return s;
  return CalibrationName{std::string(parts[1]), std::string(parts[3])};
}

std::string RobotName(absl::string_view robot_id) { return absl::StrCat("robots/", robot_id); }

std::string CalibrationResourceName(absl::string_view robot_id, absl::string_view calibration_id) {
  return absl::StrCat("robots/", robot_id, "/calibrations/", calibration_id);
}

std::string SessionResourceName(absl::string_view robot_id, absl::string_view session_id) {
  return absl::StrCat("robots/", robot_id, "/sessions/", session_id);
}

std::string EncodePageToken(absl::string_view last_id) {
  return absl::WebSafeBase64Escape(absl::StrCat(kPageTokenPrefix, last_id));
}

absl::StatusOr<std::string> DecodePageToken(absl::string_view token) {
  if (token.empty()) return std::string();
  std::string decoded;
  if (!absl::WebSafeBase64Unescape(token, &decoded) ||
      !absl::StartsWith(decoded, kPageTokenPrefix)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "page_token: %s is not a token this server issued; pass next_page_token back "
        "unchanged",
        QuoteForError(token)));
  }
  return decoded.substr(kPageTokenPrefix.size());
}

absl::StatusOr<PageRequest> ParsePageRequest(int page_size, absl::string_view page_token) {
  absl::StatusOr<int> size = NormalizePageSize(page_size);
  if (!size.ok()) return size.status();
  absl::StatusOr<std::string> after = DecodePageToken(page_token);
  if (!after.ok()) return after.status();
  return PageRequest{*size, *std::move(after)};
}

absl::StatusOr<int> NormalizePageSize(int page_size) {
  if (page_size < 0) {
    return absl::InvalidArgumentError(
        absl::StrFormat("page_size: %d is negative; must be 0 (default 50) to 1000", page_size));
  }
  if (page_size == 0) return 50;
  return std::min(page_size, 1000);
}

std::string GenerateId(absl::string_view prefix) {
  static thread_local std::mt19937_64 rng{std::random_device{}()};
  return absl::StrFormat("%s-%012x", prefix, rng() & 0xffffffffffffULL);
}

}  // namespace calib::server
