#include "calib/testing/builtin_hand.h"

#include <cstdio>
#include <cstdlib>
#include <cstring>

#include "absl/strings/str_cat.h"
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

std::string TetrahedronStl() {
  const float v[4][3] = {{0, 0, 0}, {0.01f, 0, 0}, {0, 0.01f, 0}, {0, 0, 0.01f}};
  const int faces[4][3] = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}};
  std::string stl(80, ' ');  // header
  auto put = [&stl](const void* p, size_t n) { stl.append(static_cast<const char*>(p), n); };
  const uint32_t count = 4;
  put(&count, 4);
  for (const auto& f : faces) {
    const float normal[3] = {0, 0, 0};  // MuJoCo recomputes normals
    put(normal, sizeof(normal));
    for (int k : f) put(v[k], sizeof(v[k]));
    const uint16_t attribute = 0;
    put(&attribute, 2);
  }
  return stl;
}

ModelBundle BuiltinHandBundle() {
  absl::StatusOr<std::string> hand = ReadFileToString(ModelsDir() + "/shadow_hand/hand.xml");
  const size_t begin = hand.ok() ? hand->find("<worldbody>") : std::string::npos;
  const size_t end = hand.ok() ? hand->find("</worldbody>") : std::string::npos;
  if (begin == std::string::npos || end == std::string::npos) {
    std::fprintf(stderr, "cannot split the built-in hand's worldbody\n");
    std::abort();
  }
  const size_t end_tag = end + std::strlen("</worldbody>");
  std::string worldbody = hand->substr(begin, end_tag - begin);
  worldbody.insert(std::strlen("<worldbody>"),
                   "\n    <body name=\"bundle_plate\" pos=\"0 0 -0.3\">\n"
                   "      <geom type=\"mesh\" mesh=\"plate\" contype=\"0\" conaffinity=\"0\"/>\n"
                   "    </body>");
  ModelBundle bundle;
  bundle.main_name = "hand.xml";
  bundle.mjcf = absl::StrCat(hand->substr(0, begin),
                             "<compiler meshdir=\"meshes\"/>\n"
                             "  <asset>\n    <mesh name=\"plate\" file=\"plate.stl\"/>\n  </asset>\n"
                             "  <include file=\"parts/worldbody.xml\"/>",
                             hand->substr(end_tag));
  bundle.files.push_back({"parts/worldbody.xml", absl::StrCat("<mujoco>\n", worldbody, "\n</mujoco>\n")});
  bundle.files.push_back({"meshes/plate.stl", TetrahedronStl()});
  return bundle;
}

}  // namespace calib::testing
