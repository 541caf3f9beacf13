#include "calib/testing/builtin_hand.h"

#include <cstdio>
#include <cstdlib>

#include "calib/robot_spec_proto.h"

namespace calib::testing {

std::string ModelsDir() {
  const char* dir = std::getenv("CALIB_MODELS_DIR");
  return dir != nullptr && *dir != '\0' ? dir : "models";
}

const ComposedModel& BuiltinHand() {
  // Built on first use and kept for the whole binary (never destroyed, so no
  // order-of-destruction issues with MuJoCo at exit).
  static const ComposedModel* hand = [] {
    absl::StatusOr<RobotSpec> spec = RobotSpecFromJsonFile(ModelsDir() + "/shadow_hand/robot.json");
    absl::StatusOr<ComposedModel> composed =
        spec.ok() ? ComposeModelFromFile(ModelsDir() + "/shadow_hand/hand.xml", *spec, {})
                  : absl::StatusOr<ComposedModel>(spec.status());
    if (!composed.ok()) {
      std::fprintf(stderr, "cannot compose the built-in hand: %s\n",
                   composed.status().ToString().c_str());
      std::abort();
    }
    return new ComposedModel(std::move(*composed));
  }();
  return *hand;
}

}  // namespace calib::testing
