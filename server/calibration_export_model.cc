// The model-fidelity part of the exports: ExportCorrectedMjcf
// (calibration_export.h), the robot's MJCF with the identified kinematic
// corrections written into it, and the JSON export's "model_fidelity".
//
// The document is edited as text, not re-printed: tinyxml2 parses it (to
// validate it, check the compiler settings and find the elements by name),
// and a small scanner over the original bytes finds the same elements' start
// tags in document order, so that only the edited attribute values change and
// the user's layout, comments and quoting survive (a diff against the
// original shows just the corrections). The result is re-parsed and every
// edit checked before it is returned.
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_replace.h"
#include "absl/strings/str_split.h"
#include "server/calibration_export.h"
#include "server/calibration_export_internal.h"
#include "tinyxml2.h"

namespace calib::server {
namespace {

using ::tinyxml2::XMLDocument;
using ::tinyxml2::XMLElement;

// A compiled body_pos that differs from the MJCF's `pos` by more than this
// means the document is not the one the calibration was computed with (or
// `pos` means something else in it).
constexpr double kNominalToleranceM = 1e-9;

// One attribute in a start tag: [value_begin, value_end) is its value
// between the quotes.
struct TagAttribute {
  std::string name;
  size_t value_begin = 0;
  size_t value_end = 0;
};

// An element's start tag in the original text.
struct StartTag {
  std::vector<TagAttribute> attributes;
  size_t begin = 0;        // the '<'
  size_t insert_at = 0;    // after the last attribute (or the name): where a new one goes
};

// The start tags of `text`, in document order (the order of tinyxml2's
// pre-order element traversal). Only called on text tinyxml2 parsed, so the
// markup is well formed; comments, CDATA, processing instructions and the
// DOCTYPE are skipped. Attribute values cannot contain '<' but may contain
// '>', so tags are read attribute by attribute.
absl::StatusOr<std::vector<StartTag>> ScanStartTags(std::string_view text) {
  std::vector<StartTag> tags;
  auto skip_past = [&](size_t from, std::string_view end) -> absl::StatusOr<size_t> {
    const size_t at = text.find(end, from);
    if (at == std::string_view::npos) return absl::InternalError("MJCF scan: unterminated markup");
    return at + end.size();
  };
  auto is_space = [](char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r'; };
  size_t i = 0;
  while ((i = text.find('<', i)) != std::string_view::npos) {
    const std::string_view rest = text.substr(i);
    absl::StatusOr<size_t> next;
    if (rest.starts_with("<!--")) {
      next = skip_past(i + 4, "-->");
    } else if (rest.starts_with("<![CDATA[")) {
      next = skip_past(i + 9, "]]>");
    } else if (rest.starts_with("<?")) {
      next = skip_past(i + 2, "?>");
    } else if (rest.starts_with("<!")) {  // DOCTYPE, maybe with an internal subset
      const size_t subset = text.find('[', i), close = text.find('>', i);
      next = subset < close ? skip_past(subset, "]") : skip_past(i, ">");
      if (next.ok() && subset < close) next = skip_past(*next, ">");
    } else if (rest.starts_with("</")) {
      next = skip_past(i, ">");
    } else {
      StartTag tag;
      tag.begin = i;
      size_t j = i + 1;
      while (j < text.size() && !is_space(text[j]) && text[j] != '/' && text[j] != '>') ++j;
      tag.insert_at = j;
      while (true) {
        while (j < text.size() && is_space(text[j])) ++j;
        if (j >= text.size()) return absl::InternalError("MJCF scan: unterminated start tag");
        if (text[j] == '>' || text[j] == '/') break;
        TagAttribute a;
        const size_t name_begin = j;
        while (j < text.size() && text[j] != '=' && !is_space(text[j])) ++j;
        a.name = std::string(text.substr(name_begin, j - name_begin));
        while (j < text.size() && (is_space(text[j]) || text[j] == '=')) ++j;
        if (j >= text.size() || (text[j] != '"' && text[j] != '\'')) {
          return absl::InternalError("MJCF scan: attribute without a quoted value");
        }
        const size_t close = text.find(text[j], j + 1);
        if (close == std::string_view::npos) {
          return absl::InternalError("MJCF scan: unterminated attribute value");
        }
        a.value_begin = j + 1;
        a.value_end = close;
        j = close + 1;
        tag.insert_at = j;
        tag.attributes.push_back(std::move(a));
      }
      tags.push_back(std::move(tag));
      next = j + 1;
    }
    if (!next.ok()) return next.status();
    i = *next;
  }
  return tags;
}

// The shortest %g form (at least 9 digits) that reads back as exactly v:
// MuJoCo then compiles the very doubles the corrected model had.
std::string Number(double v) {
  v += 0.0;  // no "-0"
  for (int digits = 9; digits < 17; ++digits) {
    std::string s = absl::StrFormat("%.*g", digits, v);
    if (std::strtod(s.c_str(), nullptr) == v) return s;
  }
  return absl::StrFormat("%.17g", v);
}

std::string Vec3Text(const google::protobuf::RepeatedField<double>& v) {
  return absl::StrCat(Number(v[0]), " ", Number(v[1]), " ", Number(v[2]));
}

// Three finite values (and, for an axis, not zero).
absl::Status CheckVec3(const google::protobuf::RepeatedField<double>& v, const std::string& label,
                       bool axis) {
  if (v.size() != 3 || !std::isfinite(v[0]) || !std::isfinite(v[1]) || !std::isfinite(v[2])) {
    return absl::InvalidArgumentError(absl::StrCat(label, ": must be 3 finite values"));
  }
  if (axis && std::hypot(v[0], v[1], v[2]) < 1e-9) {
    return absl::InvalidArgumentError(absl::StrCat(label, ": a zero axis"));
  }
  return absl::OkStatus();
}

std::optional<std::vector<double>> ParseVec3(const char* text) {
  std::vector<double> out;
  for (absl::string_view part :
       absl::StrSplit(text, absl::ByAnyChar(" \t\r\n"), absl::SkipEmpty())) {
    const std::string s(part);
    char* end = nullptr;
    out.push_back(std::strtod(s.c_str(), &end));
    if (end == s.c_str() || *end != '\0') return std::nullopt;
  }
  if (out.size() != 3) return std::nullopt;
  return out;
}

// XML comments may not contain "--" (nor end in '-').
std::string CommentSafe(std::string s) {
  for (char& ch : s) {
    if (static_cast<unsigned char>(ch) < 0x20 || ch == 0x7f) ch = ' ';
  }
  while (s.find("--") != std::string::npos) s = absl::StrReplaceAll(s, {{"--", "- -"}});
  return s;
}

// Every element of `doc` in pre-order (document order of the start tags).
std::vector<XMLElement*> PreOrder(XMLDocument& doc) {
  std::vector<XMLElement*> out;
  auto walk = [&](auto&& self, XMLElement* e) -> void {
    out.push_back(e);
    for (XMLElement* c = e->FirstChildElement(); c != nullptr; c = c->NextSiblingElement()) {
      self(self, c);
    }
  };
  for (XMLElement* e = doc.FirstChildElement(); e != nullptr; e = e->NextSiblingElement()) {
    walk(walk, e);
  }
  return out;
}

// One attribute edit: element (pre-order index) and attribute name, value.
struct Edit {
  int element = 0;
  std::string attribute;
  std::string value;
};

using Json = nlohmann::ordered_json;

using internal::ArrayJson;

Json ConsistencyJson(const v1::ModelConsistency& c) {
  Json bodies = Json::array();
  for (const v1::BodyConsistency& b : c.bodies()) {
    bodies.push_back(Json{{"body", b.body()},
                          {"markers", ArrayJson(b.markers())},
                          {"chi2", b.chi2()},
                          {"dof", b.dof()},
                          {"chi2_per_dof", b.chi2_per_dof()},
                          {"excess", b.excess()},
                          {"excess_sigma", b.excess_sigma()},
                          {"reference", b.reference()},
                          {"mismatch", b.mismatch()}});
  }
  return Json{{"reference_chi2_per_dof", c.reference_chi2_per_dof()},
              {"reference_from_markers", c.reference_from_markers()},
              {"mismatch", c.mismatch()},
              {"bodies", bodies}};
}

}  // namespace

namespace internal {

Json ModelFidelityJson(const v1::ModelFidelity& model) {
  Json corrections = Json::array();
  for (const v1::KinematicCorrection& c : model.corrections()) {
    corrections.push_back(Json{{"name", c.name()},
                               {"joint", c.joint()},
                               {"body", c.body()},
                               {"kind", v1::KinematicCorrectionKind_Name(c.kind())},
                               {"component", c.component()},
                               {"direction", ArrayJson(c.direction())},
                               {"unit", v1::CorrectionUnit_Name(c.unit())},
                               {"value", c.value()},
                               {"unprojected_value", c.unprojected_value()},
                               {"prior_sigma", c.prior_sigma()},
                               {"posterior_sigma", c.posterior_sigma()},
                               {"data_sigma", c.data_sigma()},
                               {"identified", c.identified()}});
  }
  Json bodies = Json::array();
  for (const v1::CorrectedBody& b : model.bodies()) {
    bodies.push_back(Json{{"body", b.body()},
                          {"joint", b.joint()},
                          {"pos_m", ArrayJson(b.pos_m())},
                          {"nominal_pos_m", ArrayJson(b.nominal_pos_m())}});
  }
  Json joints = Json::array();
  for (const v1::CorrectedJoint& j : model.joints()) {
    joints.push_back(Json{{"joint", j.joint()},
                          {"body", j.body()},
                          {"axis", ArrayJson(j.axis())},
                          {"nominal_axis", ArrayJson(j.nominal_axis())},
                          {"pos_m", ArrayJson(j.pos_m())},
                          {"nominal_pos_m", ArrayJson(j.nominal_pos_m())}});
  }
  return Json{
      {"identification_ran", model.identification_ran()},
      {"nominal", ConsistencyJson(model.nominal())},
      {"corrected", model.identification_ran() ? ConsistencyJson(model.corrected()) : Json()},
      {"parameters", model.corrections_size()},
      {"identified_rank", model.identified_rank()},
      {"corrections", corrections},
      {"bodies", bodies},
      {"joints", joints}};
}

}  // namespace internal

absl::StatusOr<std::string> ExportCorrectedMjcf(const calib::v1::CalibrationResult& result,
                                                std::string_view mjcf,
                                                const calib::v1::Robot& robot,
                                                const ExportContext& context) {
  XMLDocument doc;
  if (doc.Parse(mjcf.data(), mjcf.size()) != tinyxml2::XML_SUCCESS) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "the robot's MJCF is not valid XML (line %d): %s", doc.ErrorLineNum(), doc.ErrorStr()));
  }
  XMLElement* root = doc.RootElement();
  if (root == nullptr || std::string_view(root->Name()) != "mujoco") {
    return absl::InvalidArgumentError("the robot's MJCF has no <mujoco> root element");
  }
  // Elements by pre-order index, the order the scanner sees them in.
  const std::vector<XMLElement*> elements = PreOrder(doc);
  std::map<std::string, int> joints;  // joint name -> element index (joints in bodies)
  for (size_t k = 0; k < elements.size(); ++k) {
    const XMLElement* e = elements[k];
    const std::string_view tag = e->Name();
    const XMLElement* parent = e->Parent() != nullptr ? e->Parent()->ToElement() : nullptr;
    if (tag == "joint" && parent != nullptr && std::string_view(parent->Name()) == "body" &&
        e->Attribute("name") != nullptr) {
      joints.emplace(e->Attribute("name"), static_cast<int>(k));
    }
    if (tag == "include") {
      return absl::FailedPreconditionError(absl::StrFormat(
          "the robot's MJCF includes \"%s\" (line %d): the corrected export needs one "
          "self-contained document",
          e->Attribute("file") != nullptr ? e->Attribute("file") : "", e->GetLineNum()));
    }
    if (tag == "compiler" && e->Attribute("coordinate") != nullptr &&
        absl::AsciiStrToLower(e->Attribute("coordinate")) == "global") {
      return absl::FailedPreconditionError(absl::StrFormat(
          "the robot's MJCF uses <compiler coordinate=\"global\"> (line %d): body and joint "
          "positions are then world coordinates, not the local frames the corrections are in; "
          "convert it to local coordinates first",
          e->GetLineNum()));
    }
  }

  const v1::ModelFidelity& model = result.model();
  std::vector<Edit> edits;
  auto element_of_joint = [&](const std::string& joint,
                              const std::string& label) -> absl::StatusOr<int> {
    auto it = joints.find(joint);
    if (it == joints.end()) {
      return absl::FailedPreconditionError(absl::StrFormat(
          "%s: the robot's MJCF has no joint \"%s\" in a body (not the model the calibration "
          "was computed with)",
          label, joint));
    }
    return it->second;
  };
  auto index_of = [&](const XMLElement* e) {
    for (size_t k = 0; k < elements.size(); ++k) {
      if (elements[k] == e) return static_cast<int>(k);
    }
    return -1;
  };
  for (int i = 0; i < model.bodies_size(); ++i) {
    const v1::CorrectedBody& b = model.bodies(i);
    const std::string label = absl::StrFormat("model.bodies[%d] (body \"%s\")", i, b.body());
    if (absl::Status s = CheckVec3(b.pos_m(), label + ".pos_m", false); !s.ok()) return s;
    absl::StatusOr<int> joint = element_of_joint(b.joint(), label);
    if (!joint.ok()) return joint.status();
    const XMLElement* body = elements[*joint]->Parent()->ToElement();
    const char* name = body->Attribute("name");
    if (std::string_view(name != nullptr ? name : "") != b.body()) {
      return absl::FailedPreconditionError(absl::StrFormat(
          "%s: joint \"%s\" is in body \"%s\" in the robot's MJCF (line %d)", label, b.joint(),
          name != nullptr ? name : "", body->GetLineNum()));
    }
    // The stored nominal position must be what the document says: else
    // `pos` does not mean what the corrections assume.
    if (b.nominal_pos_m_size() == 3) {
      std::optional<std::vector<double>> now =
          body->Attribute("pos") != nullptr ? ParseVec3(body->Attribute("pos"))
                                            : std::vector<double>{0, 0, 0};
      for (int a = 0; now && a < 3; ++a) {
        if (std::abs((*now)[a] - b.nominal_pos_m(a)) > kNominalToleranceM) now.reset();
      }
      if (!now) {
        return absl::FailedPreconditionError(absl::StrFormat(
            "%s: its pos in the robot's MJCF (line %d: \"%s\") is not the compiled nominal "
            "position %s the calibration was computed with",
            label, body->GetLineNum(), body->Attribute("pos") ? body->Attribute("pos") : "",
            Vec3Text(b.nominal_pos_m())));
      }
    }
    edits.push_back({index_of(body), "pos", Vec3Text(b.pos_m())});
  }
  for (int i = 0; i < model.joints_size(); ++i) {
    const v1::CorrectedJoint& j = model.joints(i);
    const std::string label = absl::StrFormat("model.joints[%d] (joint \"%s\")", i, j.joint());
    if (absl::Status s = CheckVec3(j.axis(), label + ".axis", true); !s.ok()) return s;
    absl::StatusOr<int> element = element_of_joint(j.joint(), label);
    if (!element.ok()) return element.status();
    // Explicit, so that no default class can override it.
    edits.push_back({*element, "axis", Vec3Text(j.axis())});
    // The anchor only when it moved (AXIS_SHIFT): otherwise the document's
    // own pos (or its default) stays.
    if (j.pos_m_size() == 3 && j.nominal_pos_m_size() == 3) {
      if (absl::Status s = CheckVec3(j.pos_m(), label + ".pos_m", false); !s.ok()) return s;
      bool moved = false;
      for (int a = 0; a < 3; ++a) moved |= j.pos_m(a) != j.nominal_pos_m(a);
      if (moved) edits.push_back({*element, "pos", Vec3Text(j.pos_m())});
    }
  }

  absl::StatusOr<std::vector<StartTag>> tags = ScanStartTags(mjcf);
  if (!tags.ok()) return tags.status();
  if (tags->size() != elements.size()) {
    return absl::InternalError(absl::StrFormat(
        "MJCF scan found %d start tags where the parser found %d elements", tags->size(),
        elements.size()));
  }
  // Splices, applied back to front so earlier offsets stay valid.
  struct Splice {
    size_t begin, end;
    std::string text;
  };
  std::vector<Splice> splices;
  for (const Edit& e : edits) {
    const StartTag& tag = (*tags)[e.element];
    const TagAttribute* existing = nullptr;
    for (const TagAttribute& a : tag.attributes) {
      if (a.name == e.attribute) existing = &a;
    }
    if (existing != nullptr) {
      splices.push_back({existing->value_begin, existing->value_end, e.value});
    } else {
      splices.push_back({tag.insert_at, tag.insert_at,
                         absl::StrCat(" ", e.attribute, "=\"", e.value, "\"")});
    }
  }
  // The header comment, before the root element.
  int identified = 0;
  for (const v1::KinematicCorrection& c : model.corrections()) identified += c.identified();
  std::string header = absl::StrCat("<!-- Corrected by calib (docs/export.md): robot ",
                                    CommentSafe(robot.name()), ", calibration ",
                                    CommentSafe(result.name()));
  if (!context.created_by.empty()) absl::StrAppend(&header, ", by ", CommentSafe(context.created_by));
  if (!context.create_time.empty()) absl::StrAppend(&header, " at ", CommentSafe(context.create_time));
  absl::StrAppend(&header, ".\n     ");
  if (!model.identification_ran()) {
    absl::StrAppend(&header,
                    "No kinematic identification ran for this calibration: the model is the "
                    "robot's MJCF unchanged. -->\n");
  } else {
    absl::StrAppend(
        &header,
        absl::StrFormat("Kinematic identification: %d corrections, rank %d identified (%d on "
                        "their own); %d body positions and %d joint axes set from the corrected "
                        "model, everything else as in the robot's MJCF. -->\n",
                        model.corrections_size(), model.identified_rank(), identified,
                        model.bodies_size(), model.joints_size()));
  }
  splices.push_back({(*tags)[0].begin, (*tags)[0].begin, std::move(header)});
  std::sort(splices.begin(), splices.end(),
            [](const Splice& a, const Splice& b) { return a.begin > b.begin; });
  std::string out(mjcf);
  for (const Splice& s : splices) out.replace(s.begin, s.end - s.begin, s.text);

  // Every edit must read back as written, and nothing else may have moved.
  XMLDocument check;
  if (check.Parse(out.data(), out.size()) != tinyxml2::XML_SUCCESS) {
    return absl::InternalError(
        absl::StrCat("the corrected MJCF does not parse: ", check.ErrorStr()));
  }
  const std::vector<XMLElement*> after = PreOrder(check);
  if (after.size() != elements.size()) {
    return absl::InternalError("the corrected MJCF has a different number of elements");
  }
  for (const Edit& e : edits) {
    const char* v = after[e.element]->Attribute(e.attribute.c_str());
    if (v == nullptr || e.value != v ||
        std::string_view(after[e.element]->Name()) != elements[e.element]->Name()) {
      return absl::InternalError(absl::StrFormat(
          "the corrected MJCF's %s at line %d does not read back as written",
          e.attribute, elements[e.element]->GetLineNum()));
    }
  }
  return out;
}

}  // namespace calib::server
