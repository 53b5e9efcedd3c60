#pragma once

// Minimal CSV reading for the toolkit's small ground-truth tables: comma
// separated, optional double quotes around a field ("" inside quotes is a
// quote), CRLF accepted, surrounding spaces trimmed. Internal to colmap_ext.

#include <string>
#include <vector>

namespace treemorph::csv_util {

struct CsvRow {
  int line = 0;  // 1-based line number
  std::vector<std::string> fields;
};

// Splits text into rows, skipping blank lines. Throws InputError(path, "line
// N: ...") for an unterminated quote.
std::vector<CsvRow> ParseCsv(const std::string& text, const std::string& path);

// Parses a finite double; throws InputError(path, "line N: <column> ...").
double ParseNumber(const std::string& field, const std::string& path, int line,
                   const std::string& column);

// Index of `name` in the header row, or -1.
int ColumnIndex(const CsvRow& header, const std::string& name);

}  // namespace treemorph::csv_util
