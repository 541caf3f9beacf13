#include "calib/robot_spec.h"

namespace calib {
namespace {

template <typename T, typename Key>
int IndexOf(const std::vector<T>& items, const std::string& name, Key key) {
  for (size_t i = 0; i < items.size(); ++i) {
    if (items[i].*key == name) return static_cast<int>(i);
  }
  return -1;
}

}  // namespace

int RobotSpec::SensorIndex(const std::string& joint) const {
  return IndexOf(sensors, joint, &SensorSpec::joint);
}
int RobotSpec::MarkerIndex(const std::string& id) const {
  return IndexOf(markers, id, &MarkerSpec::id);
}
int RobotSpec::ExtensionIndex(const std::string& name) const {
  return IndexOf(extensions, name, &ExtensionSpec::name);
}
int RobotSpec::FingertipIndex(const std::string& name) const {
  return IndexOf(fingertips, name, &FingertipSpec::name);
}

}  // namespace calib
