#include "colmap_ext/csv_util.h"

#include <cmath>
#include <cstdlib>

#include "colmap_ext/error.h"

namespace treemorph::csv_util {
namespace {

std::string Trim(const std::string& s) {
  const size_t b = s.find_first_not_of(" \t\r");
  if (b == std::string::npos) return "";
  const size_t e = s.find_last_not_of(" \t\r");
  return s.substr(b, e - b + 1);
}

}  // namespace

std::vector<CsvRow> ParseCsv(const std::string& text, const std::string& path) {
  std::vector<CsvRow> rows;
  size_t pos = 0;
  int line = 0;
  // Skip a UTF-8 byte order mark.
  if (text.compare(0, 3, "\xEF\xBB\xBF") == 0) pos = 3;
  while (pos < text.size()) {
    ++line;
    CsvRow row;
    row.line = line;
    std::string field;
    bool quoted = false, in_quotes = false;
    const int start_line = line;
    while (pos < text.size()) {
      const char c = text[pos++];
      if (in_quotes) {
        if (c == '"') {
          if (pos < text.size() && text[pos] == '"') {
            field += '"';
            ++pos;
          } else {
            in_quotes = false;
          }
        } else {
          if (c == '\n') ++line;
          field += c;
        }
      } else if (c == '"' && Trim(field).empty()) {
        in_quotes = quoted = true;
        field.clear();
      } else if (c == ',') {
        row.fields.push_back(quoted ? field : Trim(field));
        field.clear();
        quoted = false;
      } else if (c == '\n') {
        break;
      } else {
        field += c;
      }
    }
    if (in_quotes) {
      throw InputError(
          path, "line " + std::to_string(start_line) + ": unterminated quote");
    }
    row.fields.push_back(quoted ? field : Trim(field));
    const bool blank = row.fields.size() == 1 && row.fields[0].empty();
    if (!blank) rows.push_back(std::move(row));
  }
  return rows;
}

double ParseNumber(const std::string& field, const std::string& path, int line,
                   const std::string& column) {
  const std::string where = "line " + std::to_string(line) + ": " + column;
  if (field.empty()) throw InputError(path, where + " is empty");
  char* end = nullptr;
  const double v = std::strtod(field.c_str(), &end);
  if (end != field.c_str() + field.size() || !std::isfinite(v)) {
    throw InputError(path, where + " \"" + field + "\" is not a number");
  }
  return v;
}

int ColumnIndex(const CsvRow& header, const std::string& name) {
  for (size_t i = 0; i < header.fields.size(); ++i) {
    if (header.fields[i] == name) return static_cast<int>(i);
  }
  return -1;
}

}  // namespace treemorph::csv_util
