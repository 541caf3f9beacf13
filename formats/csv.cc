#include "formats/csv.h"

#include <sys/stat.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <unordered_map>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"

namespace calib::formats {
namespace {

// Longest cell text quoted in an error message.
constexpr size_t kMaxQuotedCell = 40;

std::string Quote(absl::string_view cell) {
  if (cell.size() > kMaxQuotedCell)
    return absl::StrCat("'", cell.substr(0, kMaxQuotedCell), "...'");
  return absl::StrCat("'", cell, "'");
}

// Walks the lines of a text, skipping blank lines and '#' comments, and
// counting physical lines for error messages.
class LineReader {
 public:
  explicit LineReader(absl::string_view text) : text_(text) {}

  // Sets `line` to the next data line (without "\r\n") and returns true, or
  // returns false at the end of the text.
  bool Next(absl::string_view* line) {
    while (pos_ < text_.size()) {
      const char* begin = text_.data() + pos_;
      const void* newline = std::memchr(begin, '\n', text_.size() - pos_);
      size_t length = newline ? static_cast<const char*>(newline) - begin : text_.size() - pos_;
      pos_ += length + 1;
      ++line_number_;
      absl::string_view candidate(begin, length);
      if (!candidate.empty() && candidate.back() == '\r') candidate.remove_suffix(1);
      absl::string_view stripped = absl::StripLeadingAsciiWhitespace(candidate);
      if (stripped.empty() || stripped.front() == '#') continue;
      *line = candidate;
      return true;
    }
    return false;
  }

  // 1-based physical line number of the line Next() returned last.
  int64_t line_number() const { return line_number_; }

  // Upper bound of the data lines left, to reserve memory once.
  int64_t RemainingLinesBound() const {
    return std::count(text_.begin() + std::min(pos_, text_.size()), text_.end(), '\n') + 1;
  }

 private:
  absl::string_view text_;
  size_t pos_ = 0;
  int64_t line_number_ = 0;
};

// Splits a line at commas into whitespace-trimmed cells, reusing `cells`.
void SplitCells(absl::string_view line, std::vector<absl::string_view>* cells) {
  cells->clear();
  size_t start = 0;
  while (true) {
    size_t comma = line.find(',', start);
    absl::string_view cell = line.substr(
        start, comma == absl::string_view::npos ? absl::string_view::npos : comma - start);
    cells->push_back(absl::StripAsciiWhitespace(cell));
    if (comma == absl::string_view::npos) break;
    start = comma + 1;
  }
}

// Parses a whole cell as a double (std::from_chars also accepts "nan" and
// "inf"); a leading '+' is allowed. Returns false when it is not a number.
bool ParseDouble(absl::string_view cell, double* value) {
  if (!cell.empty() && cell.front() == '+') cell.remove_prefix(1);
  if (cell.empty()) return false;
  auto [end, error] = std::from_chars(cell.data(), cell.data() + cell.size(), *value);
  return error == std::errc() && end == cell.data() + cell.size();
}

// Formats errors as "<file>:<line>: <message>".
class ErrorContext {
 public:
  ErrorContext(absl::string_view file_name, const LineReader* reader)
      : file_name_(file_name), reader_(reader) {}

  absl::Status Error(absl::string_view message) const {
    return absl::InvalidArgumentError(
        absl::StrCat(file_name_, ":", reader_->line_number(), ": ", message));
  }

  absl::Status CellError(absl::string_view column, absl::string_view message,
                         absl::string_view cell) const {
    return Error(absl::StrCat("column '", column, "': ", message, ": ", Quote(cell)));
  }

 private:
  absl::string_view file_name_;
  const LineReader* reader_;
};

// Reads the header line into `cells` and checks that it starts with
// `timestamp_s` and has no duplicate or empty column names.
absl::Status ReadHeader(LineReader& reader, const ErrorContext& errors, absl::string_view file_name,
                        absl::string_view format_hint, std::vector<absl::string_view>* cells) {
  absl::string_view line;
  if (!reader.Next(&line)) {
    return absl::InvalidArgumentError(
        absl::StrCat(file_name, ": no header line (expected '", format_hint, "')"));
  }
  SplitCells(line, cells);
  if ((*cells)[0] != "timestamp_s") {
    return errors.Error(absl::StrCat("header: first column must be 'timestamp_s', found ",
                                     Quote((*cells)[0]), " (expected '", format_hint, "')"));
  }
  std::unordered_map<std::string, size_t> seen;
  for (size_t i = 0; i < cells->size(); ++i) {
    absl::string_view name = (*cells)[i];
    if (name.empty()) return errors.Error(absl::StrCat("header: column ", i + 1, " has no name"));
    auto [it, inserted] = seen.emplace(std::string(name), i);
    if (!inserted) {
      return errors.Error(absl::StrCat("header: column ", Quote(name), " appears twice (columns ",
                                       it->second + 1, " and ", i + 1, ")"));
    }
  }
  return absl::OkStatus();
}

// Parses the timestamp cell of a row and checks it does not go backwards.
absl::Status ParseTimestamp(absl::string_view cell, const ErrorContext& errors,
                            const std::vector<double>& previous, double* timestamp_s) {
  if (cell.empty()) return errors.CellError("timestamp_s", "empty cell", cell);
  if (!ParseDouble(cell, timestamp_s)) return errors.CellError("timestamp_s", "not a number", cell);
  if (!std::isfinite(*timestamp_s)) return errors.CellError("timestamp_s", "not finite", cell);
  if (!previous.empty() && *timestamp_s < previous.back()) {
    return errors.Error(absl::StrCat("column 'timestamp_s': ", *timestamp_s,
                                     " is before the previous row's ", previous.back(),
                                     " (timestamps must not decrease)"));
  }
  return absl::OkStatus();
}

absl::Status CheckCellCount(const std::vector<absl::string_view>& cells, size_t expected,
                            const ErrorContext& errors) {
  if (cells.size() == expected) return absl::OkStatus();
  return errors.Error(
      absl::StrCat("expected ", expected, " cells like the header, found ", cells.size()));
}

// The value a reader gets back from a written number: text parsed as double,
// divided by the unit's size in metres (1000 for mm), rounded to float.
float ReadBack(double file_value, double divisor) {
  return static_cast<float>(file_value / divisor);
}

// Writes the shortest decimal digits that identify the float `value` (what
// std::to_chars gives), with the decimal point moved `shift10` places right:
// 0.084147f with shift 3 is "84.147". Fixed notation unless very large or
// small. Works in a stack buffer: this runs for every cell of a download.
void AppendShiftedDigits(std::string* out, float value, int shift10) {
  char scientific[32];
  auto result = std::to_chars(scientific, scientific + sizeof(scientific), value,
                              std::chars_format::scientific);
  const char* p = scientific;  // [-]d[.ddd]e(+|-)XX
  char text[64];
  char* q = text;
  if (*p == '-') *q++ = *p++;
  char digits[16];
  int count = 0;
  digits[count++] = *p++;
  if (*p == '.') {
    for (++p; *p != 'e'; ++p) digits[count++] = *p;
  }
  if (count == 1 && digits[0] == '0') {
    *q++ = '0';
    out->append(text, q);
    return;
  }
  ++p;  // 'e'
  if (*p == '+') ++p;
  int exponent = 0;
  std::from_chars(p, result.ptr, exponent);
  // Digits before the decimal point.
  const int point = exponent + 1 + shift10;
  if (point < -5 || point > 21) {
    *q++ = digits[0];
    if (count > 1) {
      *q++ = '.';
      q = std::copy(digits + 1, digits + count, q);
    }
    *q++ = 'e';
    q = std::to_chars(q, text + sizeof(text), point - 1).ptr;
  } else if (point <= 0) {
    *q++ = '0';
    *q++ = '.';
    q = std::fill_n(q, -point, '0');
    q = std::copy(digits, digits + count, q);
  } else if (point >= count) {
    q = std::copy(digits, digits + count, q);
    q = std::fill_n(q, point - count, '0');
  } else {
    q = std::copy(digits, digits + point, q);
    *q++ = '.';
    q = std::copy(digits + point, digits + count, q);
  }
  out->append(text, q);
}

// Appends `value` (metres or a raw count) as written in a file whose unit is
// 1/divisor of it (divisor 1000: millimetres). The shortest digits of the
// float nearly always read back exactly; when they do not (the decimal sits
// on a rounding boundary), the exact product is written in full instead.
void AppendFloat(std::string* out, float value, double divisor) {
  const size_t start = out->size();
  AppendShiftedDigits(out, value, divisor == 1000.0 ? 3 : 0);
  double parsed = 0;
  std::from_chars(out->data() + start, out->data() + out->size(), parsed);
  if (ReadBack(parsed, divisor) == value) return;
  out->resize(start);
  char buffer[64];
  const double exact = static_cast<double>(value) * divisor;  // Exact for 1 and 1000.
  auto result = std::to_chars(buffer, buffer + sizeof(buffer), exact);
  out->append(buffer, result.ptr);
}

void AppendDouble(std::string* out, double value) {
  char buffer[64];
  auto result = std::to_chars(buffer, buffer + sizeof(buffer), value);
  out->append(buffer, result.ptr);
}

}  // namespace

absl::StatusOr<LengthUnit> ParseLengthUnit(absl::string_view text) {
  if (text == "mm") return LengthUnit::kMillimetre;
  if (text == "m") return LengthUnit::kMetre;
  return absl::InvalidArgumentError(
      absl::StrCat("unknown length unit ", Quote(text), " (expected 'mm' or 'm')"));
}

absl::StatusOr<MocapTable> ParseMocapCsv(absl::string_view text, absl::string_view file_name,
                                         LengthUnit unit) {
  constexpr absl::string_view kFormat = "timestamp_s,<marker>.x,<marker>.y,<marker>.z,...";
  LineReader reader(text);
  ErrorContext errors(file_name, &reader);
  std::vector<absl::string_view> header;
  if (absl::Status status = ReadHeader(reader, errors, file_name, kFormat, &header); !status.ok()) {
    return status;
  }

  // Header: groups of <id>.x, <id>.y, <id>.z with the id split at the last '.'.
  MocapTable table;
  for (size_t column = 1; column < header.size(); column += 3) {
    absl::string_view first = header[column];
    size_t dot = first.rfind('.');
    if (dot == absl::string_view::npos || first.substr(dot) != ".x") {
      return errors.Error(absl::StrCat("header: column ", column + 1, " ", Quote(first),
                                       ": expected '<marker>.x' (", kFormat, ")"));
    }
    absl::string_view id = first.substr(0, dot);
    if (id.empty()) {
      return errors.Error(absl::StrCat("header: column ", column + 1, ": empty marker id"));
    }
    for (size_t axis = 1; axis < 3; ++axis) {
      std::string expected = absl::StrCat(id, axis == 1 ? ".y" : ".z");
      if (column + axis >= header.size()) {
        return errors.Error(absl::StrCat("header: ends after column ", column + axis, ": expected ",
                                         Quote(expected)));
      }
      if (header[column + axis] != expected) {
        return errors.Error(absl::StrCat("header: column ", column + axis + 1, " ",
                                         Quote(header[column + axis]), ": expected ",
                                         Quote(expected)));
      }
    }
    table.marker_ids.emplace_back(id);
  }

  // Rows. Reserve for the worst case (every remaining line is a row).
  const size_t markers = table.marker_ids.size();
  const size_t reserve_rows = static_cast<size_t>(reader.RemainingLinesBound());
  table.timestamps_s.reserve(reserve_rows);
  table.positions_m.reserve(reserve_rows * markers * 3);
  table.visible.reserve(reserve_rows * markers);
  const double divisor = unit == LengthUnit::kMillimetre ? 1000.0 : 1.0;
  std::vector<absl::string_view> cells;
  cells.reserve(header.size());
  absl::string_view line;
  while (reader.Next(&line)) {
    SplitCells(line, &cells);
    if (absl::Status status = CheckCellCount(cells, header.size(), errors); !status.ok()) {
      return status;
    }
    double timestamp_s;
    if (absl::Status status = ParseTimestamp(cells[0], errors, table.timestamps_s, &timestamp_s);
        !status.ok()) {
      return status;
    }
    table.timestamps_s.push_back(timestamp_s);
    for (size_t marker = 0; marker < markers; ++marker) {
      // Each cell is a number or missing (empty / nan); all three agree.
      double xyz[3];
      int missing = 0;
      for (int axis = 0; axis < 3; ++axis) {
        absl::string_view cell = cells[1 + 3 * marker + axis];
        if (cell.empty()) {
          ++missing;
          continue;
        }
        if (!ParseDouble(cell, &xyz[axis])) {
          return errors.CellError(header[1 + 3 * marker + axis], "not a number", cell);
        }
        if (std::isnan(xyz[axis])) {
          ++missing;
          continue;
        }
        if (std::isinf(xyz[axis])) {
          return errors.CellError(header[1 + 3 * marker + axis], "not finite", cell);
        }
      }
      if (missing == 3) {
        table.positions_m.insert(table.positions_m.end(), {0.0f, 0.0f, 0.0f});
        table.visible.push_back(0);
      } else if (missing == 0) {
        for (double value : xyz) table.positions_m.push_back(ReadBack(value, divisor));
        table.visible.push_back(1);
      } else {
        return errors.Error(absl::StrCat(
            "marker ", Quote(table.marker_ids[marker]),
            ": x, y, z must be all numbers or all empty/nan (", Quote(cells[1 + 3 * marker]), ", ",
            Quote(cells[2 + 3 * marker]), ", ", Quote(cells[3 + 3 * marker]), ")"));
      }
    }
  }
  table.timestamps_s.shrink_to_fit();
  table.positions_m.shrink_to_fit();
  table.visible.shrink_to_fit();
  return table;
}

absl::StatusOr<MocapTable> ReadMocapCsv(const std::string& path, LengthUnit unit) {
  absl::StatusOr<std::string> text = ReadFileToString(path);
  if (!text.ok()) return text.status();
  return ParseMocapCsv(*text, path, unit);
}

absl::StatusOr<SensorTable> ParseSensorCsv(absl::string_view text, absl::string_view file_name) {
  constexpr absl::string_view kFormat = "timestamp_s,<joint>,<joint>,...";
  LineReader reader(text);
  ErrorContext errors(file_name, &reader);
  std::vector<absl::string_view> header;
  if (absl::Status status = ReadHeader(reader, errors, file_name, kFormat, &header); !status.ok()) {
    return status;
  }
  SensorTable table;
  for (size_t column = 1; column < header.size(); ++column)
    table.joints.emplace_back(header[column]);

  const size_t joints = table.joints.size();
  const size_t reserve_rows = static_cast<size_t>(reader.RemainingLinesBound());
  table.timestamps_s.reserve(reserve_rows);
  table.raw.reserve(reserve_rows * joints);
  std::vector<absl::string_view> cells;
  cells.reserve(header.size());
  absl::string_view line;
  while (reader.Next(&line)) {
    SplitCells(line, &cells);
    if (absl::Status status = CheckCellCount(cells, header.size(), errors); !status.ok()) {
      return status;
    }
    double timestamp_s;
    if (absl::Status status = ParseTimestamp(cells[0], errors, table.timestamps_s, &timestamp_s);
        !status.ok()) {
      return status;
    }
    table.timestamps_s.push_back(timestamp_s);
    for (size_t joint = 0; joint < joints; ++joint) {
      absl::string_view cell = cells[1 + joint];
      double value;
      if (cell.empty()) return errors.CellError(header[1 + joint], "empty cell", cell);
      if (!ParseDouble(cell, &value))
        return errors.CellError(header[1 + joint], "not a number", cell);
      if (!std::isfinite(value)) return errors.CellError(header[1 + joint], "not finite", cell);
      table.raw.push_back(ReadBack(value, 1.0));
    }
  }
  table.timestamps_s.shrink_to_fit();
  table.raw.shrink_to_fit();
  return table;
}

absl::StatusOr<SensorTable> ReadSensorCsv(const std::string& path) {
  absl::StatusOr<std::string> text = ReadFileToString(path);
  if (!text.ok()) return text.status();
  return ParseSensorCsv(*text, path);
}

std::string FormatMocapCsv(const MocapTable& table, LengthUnit unit) {
  const double divisor = unit == LengthUnit::kMillimetre ? 1000.0 : 1.0;
  const size_t markers = table.marker_ids.size();
  std::string out;
  // About 8 characters per coordinate; one allocation for typical data.
  out.reserve(64 + table.timestamps_s.size() * (16 + markers * 3 * 9));
  out += "timestamp_s";
  for (const std::string& id : table.marker_ids)
    absl::StrAppend(&out, ",", id, ".x,", id, ".y,", id, ".z");
  out += '\n';
  for (size_t frame = 0; frame < table.timestamps_s.size(); ++frame) {
    AppendDouble(&out, table.timestamps_s[frame]);
    for (size_t marker = 0; marker < markers; ++marker) {
      if (!table.visible[frame * markers + marker]) {
        out += ",,,";
        continue;
      }
      for (int axis = 0; axis < 3; ++axis) {
        out += ',';
        AppendFloat(&out, table.positions_m[(frame * markers + marker) * 3 + axis], divisor);
      }
    }
    out += '\n';
  }
  return out;
}

std::string FormatSensorCsv(const SensorTable& table) {
  const size_t joints = table.joints.size();
  std::string out;
  out.reserve(64 + table.timestamps_s.size() * (16 + joints * 6));
  out += "timestamp_s";
  for (const std::string& joint : table.joints) absl::StrAppend(&out, ",", joint);
  out += '\n';
  for (size_t sample = 0; sample < table.timestamps_s.size(); ++sample) {
    AppendDouble(&out, table.timestamps_s[sample]);
    for (size_t joint = 0; joint < joints; ++joint) {
      // NaN marks a joint a downloaded batch did not carry: an empty cell.
      out += ',';
      float raw = table.raw[sample * joints + joint];
      if (!std::isnan(raw)) AppendFloat(&out, raw, 1.0);
    }
    out += '\n';
  }
  return out;
}

absl::Status WriteMocapCsv(const MocapTable& table, LengthUnit unit, const std::string& path) {
  return WriteFileAtomically(path, FormatMocapCsv(table, unit));
}

absl::Status WriteSensorCsv(const SensorTable& table, const std::string& path) {
  return WriteFileAtomically(path, FormatSensorCsv(table));
}

absl::StatusOr<std::string> ReadFileToString(const std::string& path) {
  std::FILE* file = std::fopen(path.c_str(), "rb");
  if (file == nullptr) {
    int error = errno;
    std::string message = absl::StrCat("cannot open ", path, ": ", std::strerror(error));
    return error == ENOENT ? absl::NotFoundError(message) : absl::FailedPreconditionError(message);
  }
  // One read into a buffer of the file's size (large CSVs: no regrowing);
  // then chunks in case the file grew or has no size (a pipe).
  std::string contents;
  struct stat info;
  if (fstat(fileno(file), &info) == 0 && S_ISREG(info.st_mode)) {
    contents.resize(static_cast<size_t>(info.st_size));
    contents.resize(std::fread(contents.data(), 1, contents.size(), file));
  }
  char buffer[1 << 16];
  size_t n;
  while ((n = std::fread(buffer, 1, sizeof(buffer), file)) > 0) contents.append(buffer, n);
  bool failed = std::ferror(file);
  std::fclose(file);
  if (failed) return absl::DataLossError(absl::StrCat("cannot read ", path));
  return contents;
}

absl::Status WriteFileAtomically(const std::string& path, absl::string_view contents) {
  // Write next to the target and rename, so a failed download never leaves a
  // truncated file under the requested name.
  std::string temporary = path + ".partial";
  std::FILE* file = std::fopen(temporary.c_str(), "wb");
  if (file == nullptr) {
    return absl::FailedPreconditionError(
        absl::StrCat("cannot create ", temporary, ": ", std::strerror(errno)));
  }
  bool ok = std::fwrite(contents.data(), 1, contents.size(), file) == contents.size();
  ok = (std::fclose(file) == 0) && ok;
  if (!ok || std::rename(temporary.c_str(), path.c_str()) != 0) {
    std::string message = absl::StrCat("cannot write ", path, ": ", std::strerror(errno));
    std::remove(temporary.c_str());
    return absl::DataLossError(message);
  }
  return absl::OkStatus();
}

}  // namespace calib::formats
