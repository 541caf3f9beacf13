// Bearer-token authentication and role-based authorisation.
//
// Tokens are random secrets ("calib_" + 40 hex chars) handed out once;
// only their SHA-256 is stored. Roles (storage::Role):
//   admin  - everything;
//   robot  - bound to one robot: read it, create/seal sessions under it,
//            upload to and read its sessions;
//   reader - read everything.
// Authenticate() answers UNAUTHENTICATED for a missing, malformed or unknown
// token; Authorize() answers PERMISSION_DENIED naming the token, its role and
// what was asked. Checks run before the resource is looked up, so a robot
// token cannot probe which other robots exist.
//
// Example:
//   absl::StatusOr<Principal> who = auth.Authenticate(context->client_metadata());
//   if (who.ok()) status = Authorize(*who, Action::kUpload, robot_id);
#ifndef CALIB_SERVER_AUTH_H_
#define CALIB_SERVER_AUTH_H_

#include <grpcpp/support/string_ref.h>

#include <map>
#include <string>

#include "absl/status/statusor.h"
#include "storage/database.h"

namespace calib::server {

struct Principal {
  std::string token_id;
  storage::Role role = storage::Role::kReader;
  std::string robot_id;  // for kRobot
};

enum class Action {
  kReadRobot,      // Get/List robots, read sessions and samples
  kManageRobots,   // Create/Delete robots
  kWriteSession,   // Create/Seal sessions, upload samples
  kDeleteSession,  // Delete sessions
  kCalibrate,      // Create/Cancel calibrations (admin; a robot token for its own robot)
};

// A new token: the secret to hand out, and the row to store (hash only).
struct NewToken {
  std::string secret;
  storage::TokenRow row;
};

// Makes a token for `role` (robot_id required exactly for kRobot).
absl::StatusOr<NewToken> MakeToken(storage::Role role, const std::string& robot_id,
                                   const std::string& label);

// Hex SHA-256 of a secret.
std::string HashSecret(const std::string& secret);

absl::StatusOr<storage::Role> ParseRole(const std::string& role);
std::string RoleName(storage::Role role);

class Authenticator {
 public:
  explicit Authenticator(storage::Database* db) : db_(db) {}

  absl::StatusOr<Principal> Authenticate(
      const std::multimap<grpc::string_ref, grpc::string_ref>& metadata) const;

 private:
  storage::Database* db_;
};

// PERMISSION_DENIED unless `who` may do `action` on `robot_id` (empty for
// actions that are not about one robot, e.g. listing).
absl::Status Authorize(const Principal& who, Action action, const std::string& robot_id);

}  // namespace calib::server

#endif  // CALIB_SERVER_AUTH_H_
