#include "tests/test_data.h"

#include <cstdlib>
#include <fstream>
#include <random>

#include <google/protobuf/util/json_util.h>

namespace calib::testing {

v1::RobotConfig BuiltinConfig() {
  const char* env = std::getenv("CALIB_MODELS_DIR");
  const std::string path = std::string(env ? env : "models") + "/shadow_hand/robot.json";
  std::ifstream in(path);
  std::string json((std::istreambuf_iterator<char>(in)), {});
  v1::RobotConfig config;
  if (json.empty() || !google::protobuf::util::JsonStringToMessage(json, &config).ok()) {
    std::fprintf(stderr, "cannot read the built-in robot config %s\n", path.c_str());
    std::abort();
  }
  return config;
}

v1::SampleBatch MakeBatch(const v1::RobotConfig& config, const BatchSpec& spec) {
  std::mt19937 rng(spec.seed * 7919u + static_cast<uint32_t>(spec.seq));
  std::normal_distribution<float> noise(0.0f, 0.05f);
  std::uniform_real_distribution<float> raw(200.0f, 3900.0f);
  std::bernoulli_distribution hidden(0.05);

  v1::SampleBatch batch;
  batch.set_seq(spec.seq);
  v1::MocapBlock* mocap = batch.mutable_mocap();
  for (const auto& marker : config.markers()) mocap->add_marker_ids(marker.id());
  const int markers = config.markers_size();
  for (int f = 0; f < spec.mocap_frames; ++f) {
    mocap->add_timestamps_s((spec.seq * spec.mocap_frames + f) / spec.mocap_rate_hz);
    for (int m = 0; m < markers; ++m) {
      for (int a = 0; a < 3; ++a) mocap->add_positions_m(0.1f * m + noise(rng));
      mocap->add_visible(!hidden(rng));
    }
  }
  v1::SensorBlock* sensors = batch.mutable_sensors();
  for (const auto& sensor : config.sensors()) sensors->add_joints(sensor.joint());
  for (int s = 0; s < spec.sensor_samples; ++s) {
    sensors->add_timestamps_s(0.008 + (spec.seq * spec.sensor_samples + s) / spec.sensor_rate_hz);
    for (int j = 0; j < config.sensors_size(); ++j) sensors->add_raw(std::round(raw(rng)));
  }
  return batch;
}

}  // namespace calib::testing
