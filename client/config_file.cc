#include "client/config_file.h"

#include <google/protobuf/descriptor.h>
#include <google/protobuf/util/json_util.h>
#include <yaml-cpp/yaml.h>

#include <charconv>
#include <cmath>
#include <nlohmann/json.hpp>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "calib/compose.h"
#include "calib/model_bundle.h"
#include "formats/csv.h"

namespace calib::client {
namespace {

using google::protobuf::Descriptor;
using google::protobuf::FieldDescriptor;

// "file:line:column: " for a YAML node (yaml-cpp marks are 0-based).
std::string Where(absl::string_view file_name, const YAML::Mark& mark) {
  if (mark.is_null()) return absl::StrCat(file_name, ": ");
  return absl::StrCat(file_name, ":", mark.line + 1, ":", mark.column + 1, ": ");
}

bool IsPlain(const YAML::Node& node) { return node.Tag() == "?"; }

// Converts a plain scalar by the YAML core schema's rules for null, booleans
// and decimal numbers; anything else stays a string.
nlohmann::json ConvertPlainScalar(const std::string& text) {
  if (text.empty() || text == "~" || text == "null" || text == "Null" || text == "NULL") {
    return nullptr;
  }
  if (text == "true" || text == "True" || text == "TRUE") return true;
  if (text == "false" || text == "False" || text == "FALSE") return false;
  // Numbers: must contain a digit (from_chars also takes "nan" and "inf").
  absl::string_view digits = text;
  if (digits.front() == '+') digits.remove_prefix(1);
  if (digits.find_first_of("0123456789") != absl::string_view::npos) {
    const char* end = digits.data() + digits.size();
    int64_t integer;
    if (auto r = std::from_chars(digits.data(), end, integer);
        r.ec == std::errc() && r.ptr == end) {
      return integer;
    }
    double real;
    if (auto r = std::from_chars(digits.data(), end, real);
        r.ec == std::errc() && r.ptr == end && std::isfinite(real)) {
      return real;
    }
  }
  // YAML spellings of the IEEE specials; proto JSON takes them as strings.
  if (text == ".inf" || text == ".Inf" || text == ".INF" || text == "+.inf") return "Infinity";
  if (text == "-.inf" || text == "-.Inf" || text == "-.INF") return "-Infinity";
  if (text == ".nan" || text == ".NaN" || text == ".NAN") return "NaN";
  return text;
}

absl::StatusOr<nlohmann::json> ConvertNode(const YAML::Node& node, absl::string_view file_name) {
  switch (node.Type()) {
    case YAML::NodeType::Undefined:
    case YAML::NodeType::Null:
      return nullptr;
    case YAML::NodeType::Scalar:
      if (IsPlain(node)) return ConvertPlainScalar(node.Scalar());
      return node.Scalar();
    case YAML::NodeType::Sequence: {
      nlohmann::json array = nlohmann::json::array();
      for (const YAML::Node& element : node) {
        absl::StatusOr<nlohmann::json> value = ConvertNode(element, file_name);
        if (!value.ok()) return value.status();
        array.push_back(*std::move(value));
      }
      return array;
    }
    case YAML::NodeType::Map: {
      nlohmann::json object = nlohmann::json::object();
      for (const auto& entry : node) {
        if (!entry.first.IsScalar()) {
          return absl::InvalidArgumentError(
              absl::StrCat(Where(file_name, entry.first.Mark()), "mapping keys must be scalars"));
        }
        absl::StatusOr<nlohmann::json> value = ConvertNode(entry.second, file_name);
        if (!value.ok()) return value.status();
        object[entry.first.Scalar()] = *std::move(value);
      }
      return object;
    }
  }
  return nullptr;
}

absl::StatusOr<YAML::Node> LoadYaml(absl::string_view yaml, absl::string_view file_name) {
  try {
    return YAML::Load(std::string(yaml));
  } catch (const YAML::Exception& e) {
    return absl::InvalidArgumentError(absl::StrCat(Where(file_name, e.mark), e.msg));
  }
}

const FieldDescriptor* FindField(const Descriptor* message, const std::string& key) {
  if (const FieldDescriptor* field = message->FindFieldByName(key)) return field;
  return message->FindFieldByCamelcaseName(key);
}

std::string FieldNames(const Descriptor* message) {
  std::vector<std::string> names;
  for (int i = 0; i < message->field_count(); ++i) names.push_back(message->field(i)->name());
  return absl::StrJoin(names, ", ");
}

// Walks the YAML tree along the message schema to report, with a line
// number, the mistakes the JSON parser would report without one: unknown
// fields, and plain scalars that became numbers or booleans where a string
// is expected (marker ids like 12 must be quoted).
absl::Status CheckAgainstSchema(const YAML::Node& node, const Descriptor* message,
                                const std::string& path, absl::string_view file_name) {
  if (!node.IsMap()) return absl::OkStatus();  // The JSON parser names the type error.
  for (const auto& entry : node) {
    const std::string key = entry.first.Scalar();
    const FieldDescriptor* field = FindField(message, key);
    const std::string field_path = path.empty() ? key : absl::StrCat(path, ".", key);
    if (field == nullptr) {
      return absl::InvalidArgumentError(
          absl::StrCat(Where(file_name, entry.first.Mark()), "unknown field '", field_path, "' (",
                       message->full_name(), " has: ", FieldNames(message), ")"));
    }
    std::vector<std::pair<YAML::Node, std::string>> values;
    if (field->is_repeated() && entry.second.IsSequence()) {
      for (size_t i = 0; i < entry.second.size(); ++i) {
        values.emplace_back(entry.second[i], absl::StrCat(field_path, "[", i, "]"));
      }
    } else {
      values.emplace_back(entry.second, field_path);
    }
    for (const auto& [value, value_path] : values) {
      if (field->type() == FieldDescriptor::TYPE_MESSAGE) {
        absl::Status status =
            CheckAgainstSchema(value, field->message_type(), value_path, file_name);
        if (!status.ok()) return status;
      } else if (field->type() == FieldDescriptor::TYPE_STRING && value.IsScalar() &&
                 IsPlain(value) && !ConvertPlainScalar(value.Scalar()).is_string() &&
                 !ConvertPlainScalar(value.Scalar()).is_null()) {
        return absl::InvalidArgumentError(absl::StrCat(
            Where(file_name, value.Mark()), value_path, ": ", value.Scalar(),
            " reads as a number or boolean, but this field is a string; quote it: ", key, ": \"",
            value.Scalar(), "\""));
      }
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<calib::v1::RobotConfig> ParseJson(const std::string& json,
                                                 absl::string_view file_name) {
  calib::v1::RobotConfig config;
  google::protobuf::util::JsonParseOptions options;
  options.ignore_unknown_fields = false;
  auto status = google::protobuf::util::JsonStringToMessage(json, &config, options);
  if (!status.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat(file_name, ": not a valid RobotConfig: ", std::string(status.message())));
  }
  return config;
}

}  // namespace

absl::StatusOr<std::string> YamlToJson(absl::string_view yaml, absl::string_view file_name) {
  absl::StatusOr<YAML::Node> root = LoadYaml(yaml, file_name);
  if (!root.ok()) return root.status();
  absl::StatusOr<nlohmann::json> json = ConvertNode(*root, file_name);
  if (!json.ok()) return json.status();
  return json->dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

absl::StatusOr<calib::v1::RobotConfig> ParseRobotConfig(absl::string_view text, ConfigFormat format,
                                                        absl::string_view file_name) {
  if (absl::StripAsciiWhitespace(text).empty()) {
    return absl::InvalidArgumentError(absl::StrCat(file_name, ": empty file"));
  }
  if (format == ConfigFormat::kJson) return ParseJson(std::string(text), file_name);

  absl::StatusOr<YAML::Node> root = LoadYaml(text, file_name);
  if (!root.ok()) return root.status();
  if (!root->IsMap()) {
    return absl::InvalidArgumentError(absl::StrCat(
        Where(file_name, root->Mark()), "expected a mapping with sensors, markers, ..."));
  }
  absl::Status schema_status =
      CheckAgainstSchema(*root, calib::v1::RobotConfig::descriptor(), "", file_name);
  if (!schema_status.ok()) return schema_status;
  absl::StatusOr<nlohmann::json> json = ConvertNode(*root, file_name);
  if (!json.ok()) return json.status();
  return ParseJson(json->dump(-1, ' ', false, nlohmann::json::error_handler_t::replace), file_name);
}

absl::StatusOr<calib::v1::RobotConfig> LoadRobotConfig(const std::string& path) {
  absl::StatusOr<std::string> text = ReadFileToString(path);
  if (!text.ok()) return text.status();
  ConfigFormat format;
  if (absl::EndsWithIgnoreCase(path, ".json")) {
    format = ConfigFormat::kJson;
  } else if (absl::EndsWithIgnoreCase(path, ".yaml") || absl::EndsWithIgnoreCase(path, ".yml")) {
    format = ConfigFormat::kYaml;
  } else {
    absl::string_view stripped = absl::StripLeadingAsciiWhitespace(*text);
    format =
        !stripped.empty() && stripped.front() == '{' ? ConfigFormat::kJson : ConfigFormat::kYaml;
  }
  return ParseRobotConfig(*text, format, path);
}

absl::Status SetMjcfModel(const std::string& path, calib::v1::Robot* robot) {
  absl::StatusOr<ModelBundle> bundle = GatherModelBundle(path, {});
  if (!bundle.ok()) {
    return absl::Status(bundle.status().code(),
                        absl::StrCat("--mjcf ", path, ": ", bundle.status().message()));
  }
  robot->set_mjcf(std::move(bundle->mjcf));
  robot->set_mjcf_file_name(bundle->main_name);
  robot->clear_mjcf_files();
  for (ModelBundleFile& file : bundle->files) {
    calib::v1::ModelFile* out = robot->add_mjcf_files();
    out->set_name(std::move(file.name));
    out->set_content(std::move(file.content));
  }
  return absl::OkStatus();
}

}  // namespace calib::client
