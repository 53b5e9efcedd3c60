#pragma once

// Sub-command registry of the `treemorph` binary (COLMAP style:
// `treemorph <command> --option value ...`). Each command lives in its own
// *_command.cc and registers itself with TREEMORPH_REGISTER_COMMAND.

#include <functional>
#include <map>
#include <string>

namespace treemorph::cli {

using CommandFunction = std::function<int(int argc, char** argv)>;

struct Command {
  std::string name;
  std::string summary;  // one line for `treemorph help`
  CommandFunction run;  // argv[0] is the command name
};

std::map<std::string, Command>& CommandRegistry();

struct CommandRegistrar {
  CommandRegistrar(const std::string& name, const std::string& summary,
                   CommandFunction run);
};

}  // namespace treemorph::cli

#define TREEMORPH_CONCAT_INNER(a, b) a##b
#define TREEMORPH_CONCAT(a, b) TREEMORPH_CONCAT_INNER(a, b)
#define TREEMORPH_REGISTER_COMMAND(name, summary, function)              \
  static ::treemorph::cli::CommandRegistrar TREEMORPH_CONCAT(            \
      treemorph_command_registrar_, __LINE__)(name, summary, function)
