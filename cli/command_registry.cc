#include "cli/command_registry.h"

namespace treemorph::cli {

std::map<std::string, Command>& CommandRegistry() {
  static std::map<std::string, Command> registry;
  return registry;
}

CommandRegistrar::CommandRegistrar(const std::string& name,
                                   const std::string& summary,
                                   CommandFunction run) {
  CommandRegistry()[name] = Command{name, summary, std::move(run)};
}

}  // namespace treemorph::cli
