// treemorph: fruit-tree morphology from two-sided RGB-D rows on top of stock
// COLMAP 3.8. `treemorph help` lists the sub-commands.

#include <iostream>
#include <string>

#include "cli/command_registry.h"

namespace {

void PrintHelp() {
  std::cout << "treemorph: fruit-tree morphology from RGB-D video of orchard "
               "rows (extends COLMAP 3.8)\n\n"
               "usage: treemorph <command> [--option value ...]\n"
               "       treemorph <command> --help\n\ncommands:\n";
  for (const auto& [name, command] : treemorph::cli::CommandRegistry()) {
    std::cout << "  " << name;
    for (size_t i = name.size(); i < 24; ++i) std::cout << ' ';
    std::cout << command.summary << "\n";
  }
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    PrintHelp();
    return 1;
  }
  const std::string name = argv[1];
  if (name == "help" || name == "--help" || name == "-h") {
    PrintHelp();
    return 0;
  }
  const auto& registry = treemorph::cli::CommandRegistry();
  const auto it = registry.find(name);
  if (it == registry.end()) {
    std::cerr << "error: unknown command '" << name
              << "' (treemorph help lists the commands)" << std::endl;
    return 2;
  }
  return it->second.run(argc - 1, argv + 1);
}
