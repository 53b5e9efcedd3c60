#pragma once

// A small COLMAP-style option parser: `--name value` pairs (and `--flag` for
// booleans, which also accept `--flag 0|1|true|false`). Each option is bound
// to a variable with a default and a help line; `--help` prints them.
// Unknown options, missing values and malformed numbers raise
// std::invalid_argument naming the option, which the command turns into one
// error line and exit code 2.

#include <functional>
#include <string>
#include <vector>

#include "colmap_ext/row_dataset.h"

namespace treemorph::cli {

class Options {
 public:
  Options(std::string command, std::string description);

  void AddRequired(const std::string& name, std::string* value,
                   const std::string& help);
  void Add(const std::string& name, std::string* value,
           const std::string& help);
  void Add(const std::string& name, double* value, const std::string& help);
  void Add(const std::string& name, int* value, const std::string& help);
  void Add(const std::string& name, bool* value, const std::string& help);

  // The options of every command that reads a row dataset (as COLMAP's
  // AddDatabaseOptions): --row_path (required) and --allow_missing_depth
  // (default: load->allow_missing_depth as given).
  void AddRowOptions(std::string* row_path, RowLoadOptions* load);

  // Parses argv[1..argc). Returns false when --help was asked for (the help
  // has been printed). Throws std::invalid_argument on bad options.
  bool Parse(int argc, char** argv);
  std::string Help() const;

 private:
  struct Entry {
    std::string name;
    std::string help;
    std::string default_text;
    bool required = false;
    bool is_bool = false;
    bool seen = false;
    std::function<void(const std::string&)> set;
  };
  Entry* Find(const std::string& name);
  void AddEntry(Entry entry);

  std::string command_;
  std::string description_;
  std::vector<Entry> entries_;
};

// Runs `body`, turning exceptions into one line on stderr:
//   InputError            -> "error: <file>: <problem>", exit 1
//   std::invalid_argument -> "error: <message>" + hint, exit 2
//   other std::exception  -> "error: <message>", exit 1
int RunGuarded(const std::string& command, const std::function<int()>& body);

}  // namespace treemorph::cli
