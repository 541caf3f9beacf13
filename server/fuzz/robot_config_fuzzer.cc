// libFuzzer target for the robot-config validator: bytes as a RobotConfig
// (protobuf JSON, as in models/*/robot.json and calibctl's --config, when the
// input starts with '{'; otherwise the binary wire form CreateRobot receives),
// validated against the compiled built-in shadow_hand model.
//
// The validator promises that calibration jobs never meet a config they
// cannot use, so an accepted config must also convert to a RobotSpec and
// compose with the model as a job does (ComposeModelFromFile). Any input must
// either be refused with INVALID_ARGUMENT naming config entries, or pass all
// three. A crash, a sanitizer report or a failed CALIB_CHECK is a bug in
// server/robot_validation.cc, calib/robot_spec_proto.cc or calib/compose.cc.
//
//   scripts/fuzz.sh robot_config 600      # corpus: server/fuzz/robot_config_corpus
#include <google/protobuf/stubs/logging.h>
#include <google/protobuf/util/json_util.h>

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <vector>

#include "absl/strings/match.h"
#include "calib/check.h"
#include "calib/compose.h"
#include "calib/model.h"
#include "calib/robot_spec_proto.h"
#include "server/robot_validation.h"

namespace {

std::string ShadowHandPath(const char* file) {
  const char* dir = std::getenv("CALIB_MODELS_DIR");
  return std::string(dir != nullptr ? dir : "models") + "/shadow_hand/" + file;
}

const calib::Model& ShadowHandModel() {
  static const calib::Model* model = [] {
    absl::StatusOr<calib::Model> loaded = calib::Model::FromFile(ShadowHandPath("hand.xml"));
    CALIB_CHECK(loaded.ok()) << loaded.status() << " (run from the source root)";
    return new calib::Model(*std::move(loaded));
  }();
  return *model;
}

bool Parse(absl::string_view bytes, calib::v1::RobotConfig* config) {
  if (absl::StartsWith(bytes, "{")) {
    return google::protobuf::util::JsonStringToMessage(
               google::protobuf::StringPiece(bytes.data(), bytes.size()), config)
        .ok();
  }
  return config->ParseFromArray(bytes.data(), static_cast<int>(bytes.size()));
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  // Invalid UTF-8 in a string field is logged per parse: noise at 10k inputs/s.
  static const bool quiet = (google::protobuf::SetLogHandler(nullptr), true);
  (void)quiet;
  const calib::Model& model = ShadowHandModel();
  calib::v1::RobotConfig config;
  if (!Parse(absl::string_view(reinterpret_cast<const char*>(data), size), &config)) return 0;

  const absl::Status valid = calib::server::ValidateRobotConfig(config, model);
  if (!valid.ok()) {
    CALIB_CHECK(valid.code() == absl::StatusCode::kInvalidArgument) << valid;
    CALIB_CHECK(absl::StartsWith(valid.message(), "config.")) << valid;  // names the entry
    return 0;
  }
  absl::StatusOr<calib::RobotSpec> spec = calib::RobotSpecFromProto(config);
  CALIB_CHECK(spec.ok()) << "validated config does not convert: " << spec.status();
  absl::StatusOr<calib::ComposedModel> composed =
      calib::ComposeModelFromFile(ShadowHandPath("hand.xml"), *spec, {});
  CALIB_CHECK(composed.ok()) << "validated config does not compose: " << composed.status();
  CALIB_CHECK(composed->marker_site_ids.size() == spec->markers.size());
  CALIB_CHECK(composed->sensor_joint_ids.size() == spec->sensors.size());
  CALIB_CHECK(composed->fingertip_site_ids.size() == spec->fingertips.size());
  CALIB_CHECK(composed->extension_tip_site_ids.size() == spec->extensions.size());
  // -1 is the composer's "not found" for an element it added (an assert in
  // debug builds): the compiled model lost it, e.g. a name cut at a NUL.
  for (const std::vector<int>* ids :
       {&composed->marker_site_ids, &composed->extension_body_ids,
        &composed->extension_tip_site_ids, &composed->fingertip_site_ids}) {
    for (int id : *ids) CALIB_CHECK(id >= 0) << "an added element is missing from the model";
  }
  return 0;
}
