// The one place where absl::Status becomes grpc::Status (the RPC edge).
#ifndef CALIB_SERVER_STATUS_CONVERT_H_
#define CALIB_SERVER_STATUS_CONVERT_H_

#include <grpcpp/support/status.h>

#include "absl/status/status.h"

namespace calib::server {

// Same code (the enums share numbering), same message.
inline grpc::Status ToGrpcStatus(const absl::Status& status) {
  if (status.ok()) return grpc::Status::OK;
  return grpc::Status(static_cast<grpc::StatusCode>(status.code()), std::string(status.message()));
}

}  // namespace calib::server

#endif  // CALIB_SERVER_STATUS_CONVERT_H_
