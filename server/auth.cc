#include "server/auth.h"

#include <openssl/rand.h>
#include <openssl/sha.h>

#include "absl/strings/ascii.h"
#include "absl/strings/escaping.h"
#include "absl/strings/match.h"
#include "absl/strings/str_format.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"

namespace calib::server {
namespace {

constexpr absl::string_view kSecretPrefix = "calib_";

std::string ActionName(Action action) {
  switch (action) {
    case Action::kReadRobot:
      return "reading robots and sessions";
    case Action::kManageRobots:
      return "creating or deleting robots";
    case Action::kWriteSession:
      return "creating, sealing or uploading to sessions";
    case Action::kDeleteSession:
      return "deleting sessions";
    case Action::kCalibrate:
      return "starting or cancelling calibrations";
  }
  return "this call";
}

}  // namespace

std::string HashSecret(const std::string& secret) {
  unsigned char digest[SHA256_DIGEST_LENGTH];
  SHA256(reinterpret_cast<const unsigned char*>(secret.data()), secret.size(), digest);
  return absl::BytesToHexString(
      absl::string_view(reinterpret_cast<const char*>(digest), sizeof(digest)));
}

absl::StatusOr<storage::Role> ParseRole(const std::string& role) {
  if (role == "admin") return storage::Role::kAdmin;
  if (role == "robot") return storage::Role::kRobot;
  if (role == "reader") return storage::Role::kReader;
  return absl::InvalidArgumentError(
      absl::StrFormat("role: \"%s\" is not a role; use admin, robot or reader", role));
}

std::string RoleName(storage::Role role) {
  switch (role) {
    case storage::Role::kAdmin:
      return "admin";
    case storage::Role::kRobot:
      return "robot";
    case storage::Role::kReader:
      return "reader";
  }
  return "unknown";
}

absl::StatusOr<NewToken> MakeToken(storage::Role role, const std::string& robot_id,
                                   const std::string& label) {
  if (role == storage::Role::kRobot && robot_id.empty()) {
    return absl::InvalidArgumentError("robot: a robot token must name its robot (--robot)");
  }
  if (role != storage::Role::kRobot && !robot_id.empty()) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "robot: only robot tokens are bound to a robot; role %s takes no --robot", RoleName(role)));
  }
  unsigned char random[20];
  if (RAND_bytes(random, sizeof(random)) != 1) {
    return absl::InternalError("token: the system random generator failed");
  }
  NewToken token;
  token.secret = absl::StrCat(kSecretPrefix, absl::BytesToHexString(absl::string_view(
                                                 reinterpret_cast<char*>(random), sizeof(random))));
  token.row.hash = HashSecret(token.secret);
  token.row.id = absl::StrCat("tok-", token.row.hash.substr(0, 10));
  token.row.role = role;
  token.row.robot_id = robot_id;
  token.row.label = label;
  token.row.create_time_us = absl::ToUnixMicros(absl::Now());
  return token;
}

absl::StatusOr<Principal> Authenticator::Authenticate(
    const std::multimap<grpc::string_ref, grpc::string_ref>& metadata) const {
  auto it = metadata.find("authorization");
  if (it == metadata.end()) {
    return absl::UnauthenticatedError(
        "missing \"authorization\" metadata; send \"Bearer <token>\" (calibctl: set CALIB_TOKEN)");
  }
  absl::string_view value(it->second.data(), it->second.size());
  if (!absl::StartsWithIgnoreCase(value, "Bearer ")) {
    return absl::UnauthenticatedError("\"authorization\" metadata must be \"Bearer <token>\"");
  }
  std::string secret(absl::StripAsciiWhitespace(value.substr(7)));
  if (!absl::StartsWith(secret, kSecretPrefix)) {
    return absl::UnauthenticatedError("the bearer token is not a calib token");
  }
  absl::StatusOr<std::optional<storage::TokenRow>> row = db_->FindTokenByHash(HashSecret(secret));
  if (!row.ok())
    return absl::UnavailableError(absl::StrCat("token lookup failed: ", row.status().message()));
  if (!row->has_value()) {
    return absl::UnauthenticatedError("the bearer token is unknown or revoked");
  }
  return Principal{(*row)->id, (*row)->role, (*row)->robot_id};
}

absl::Status Authorize(const Principal& who, Action action, const std::string& robot_id) {
  auto deny = [&](absl::string_view why) {
    return absl::PermissionDeniedError(absl::StrFormat("token %s (role %s) may not do %s: %s",
                                                       who.token_id, RoleName(who.role),
                                                       ActionName(action), why));
  };
  switch (who.role) {
    case storage::Role::kAdmin:
      return absl::OkStatus();
    case storage::Role::kReader:
      if (action == Action::kReadRobot) return absl::OkStatus();
      return deny("readers are read-only");
    case storage::Role::kRobot:
      if (action == Action::kManageRobots || action == Action::kDeleteSession) {
        return deny("robot tokens cannot do that; use an admin token");
      }
      if (robot_id.empty()) return deny("robot tokens are limited to their own robot");
      if (robot_id != who.robot_id) {
        return deny(
            absl::StrFormat("it is bound to robots/%s, not robots/%s", who.robot_id, robot_id));
      }
      return absl::OkStatus();
  }
  return deny("unknown role");
}

}  // namespace calib::server
