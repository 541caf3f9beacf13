// Pieces of the exports shared between calibration_export.cc and
// calibration_export_model.cc; not an API.
#ifndef CALIB_SERVER_CALIBRATION_EXPORT_INTERNAL_H_
#define CALIB_SERVER_CALIBRATION_EXPORT_INTERNAL_H_

#include <nlohmann/json.hpp>

#include "calib/v1/calibration.pb.h"

namespace calib::server::internal {

// A repeated proto field as a JSON array.
template <typename Repeated>
nlohmann::ordered_json ArrayJson(const Repeated& values) {
  nlohmann::ordered_json out = nlohmann::ordered_json::array();
  for (const auto& v : values) out.push_back(v);
  return out;
}

// The JSON export's "model_fidelity" object (docs/export.md).
nlohmann::ordered_json ModelFidelityJson(const calib::v1::ModelFidelity& model);

}  // namespace calib::server::internal

#endif  // CALIB_SERVER_CALIBRATION_EXPORT_INTERNAL_H_
