// Upload status of CalibServiceImpl (the streams are in stream_reactors.cc).
#include "server/calib_service.h"
#include "server/resource_names.h"
#include "server/status_convert.h"

namespace calib::server {

grpc::Status CalibServiceImpl::GetUploadStatus(grpc::ServerContext* context,
                                               const v1::GetUploadStatusRequest* request,
                                               v1::UploadStatus* response) {
  absl::StatusOr<SessionName> name =
      AuthorizeSession(context, request->session(), "session", Action::kReadRobot);
  if (!name.ok()) return ToGrpcStatus(name.status());
  absl::StatusOr<storage::UploadStatusRow> status =
      db_->GetUploadStatus(name->robot_id, name->session_id);
  if (!status.ok()) return ToGrpcStatus(status.status());
  response->set_session(request->session());
  response->set_next_seq(status->next_seq);
  response->set_mocap_frames(status->mocap_frames);
  response->set_sensor_samples(status->sensor_samples);
  response->set_last_mocap_timestamp_s(status->last_mocap_s);
  response->set_last_sensor_timestamp_s(status->last_sensor_s);
  response->set_state(status->state == storage::SessionState::kSealed ? v1::Session::SEALED
                                                                      : v1::Session::OPEN);
  return grpc::Status::OK;
}

}  // namespace calib::server
