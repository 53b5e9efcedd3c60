#include "cli/options.h"

#include <cerrno>
#include <cstdlib>
#include <iostream>
#include <sstream>
#include <stdexcept>

#include "colmap_ext/error.h"

namespace treemorph::cli {

namespace {

double ParseDouble(const std::string& name, const std::string& text) {
  char* end = nullptr;
  errno = 0;
  const double v = std::strtod(text.c_str(), &end);
  if (text.empty() || *end != '\0' || errno == ERANGE) {
    throw std::invalid_argument("--" + name + ": '" + text +
                                "' is not a number");
  }
  return v;
}

int ParseInt(const std::string& name, const std::string& text) {
  char* end = nullptr;
  errno = 0;
  const long v = std::strtol(text.c_str(), &end, 10);
  if (text.empty() || *end != '\0' || errno == ERANGE || v < INT32_MIN ||
      v > INT32_MAX) {
    throw std::invalid_argument("--" + name + ": '" + text +
                                "' is not an integer");
  }
  return static_cast<int>(v);
}

bool ParseBool(const std::string& name, const std::string& text) {
  if (text == "1" || text == "true") return true;
  if (text == "0" || text == "false") return false;
  throw std::invalid_argument("--" + name + ": '" + text +
                              "' is not 0, 1, true or false");
}

}  // namespace

Options::Options(std::string command, std::string description)
    : command_(std::move(command)), description_(std::move(description)) {}

void Options::AddEntry(Entry entry) {
  if (Find(entry.name)) {
    throw std::logic_error("option --" + entry.name + " registered twice");
  }
  entries_.push_back(std::move(entry));
}

Options::Entry* Options::Find(const std::string& name) {
  for (auto& e : entries_) {
    if (e.name == name) return &e;
  }
  return nullptr;
}

void Options::AddRequired(const std::string& name, std::string* value,
                          const std::string& help) {
  Entry e;
  e.name = name;
  e.help = help;
  e.required = true;
  e.set = [value](const std::string& v) { *value = v; };
  AddEntry(std::move(e));
}

void Options::Add(const std::string& name, std::string* value,
                  const std::string& help) {
  Entry e;
  e.name = name;
  e.help = help;
  e.default_text = value->empty() ? "" : *value;
  e.set = [value](const std::string& v) { *value = v; };
  AddEntry(std::move(e));
}

void Options::Add(const std::string& name, double* value,
                  const std::string& help) {
  Entry e;
  e.name = name;
  e.help = help;
  std::ostringstream d;
  d << *value;
  e.default_text = d.str();
  e.set = [value, name](const std::string& v) { *value = ParseDouble(name, v); };
  AddEntry(std::move(e));
}

void Options::Add(const std::string& name, int* value,
                  const std::string& help) {
  Entry e;
  e.name = name;
  e.help = help;
  e.default_text = std::to_string(*value);
  e.set = [value, name](const std::string& v) { *value = ParseInt(name, v); };
  AddEntry(std::move(e));
}

void Options::Add(const std::string& name, bool* value,
                  const std::string& help) {
  Entry e;
  e.name = name;
  e.help = help;
  e.is_bool = true;
  e.default_text = *value ? "1" : "0";
  e.set = [value, name](const std::string& v) { *value = ParseBool(name, v); };
  AddEntry(std::move(e));
}

void Options::AddRowOptions(std::string* row_path, RowLoadOptions* load) {
  AddRequired("row_path", row_path,
              "row dataset folder (rig.json, front/, back/; "
              "docs/row-format.md)");
  Add("allow_missing_depth", &load->allow_missing_depth,
      "accept colour frames without depth (used for SfM only, skipped "
      "where depth is needed)");
}

bool Options::Parse(int argc, char** argv) {
  for (int i = 1; i < argc; ++i) {
    std::string arg = argv[i];
    if (arg == "--help" || arg == "-h") {
      std::cout << Help();
      return false;
    }
    if (arg.rfind("--", 0) != 0 || arg.size() == 2) {
      throw std::invalid_argument("unexpected argument '" + arg +
                                  "' (options are --name value)");
    }
    std::string name = arg.substr(2);
    std::string value;
    bool has_value = false;
    const size_t eq = name.find('=');
    if (eq != std::string::npos) {
      value = name.substr(eq + 1);
      name = name.substr(0, eq);
      has_value = true;
    }
    Entry* e = Find(name);
    if (!e) throw std::invalid_argument("unknown option --" + name);
    if (!has_value) {
      const bool next_is_value =
          i + 1 < argc && std::string(argv[i + 1]).rfind("--", 0) != 0;
      if (next_is_value) {
        value = argv[++i];
      } else if (e->is_bool) {
        value = "1";
      } else {
        throw std::invalid_argument("option --" + name + " needs a value");
      }
    }
    e->set(value);
    e->seen = true;
  }
  for (const auto& e : entries_) {
    if (e.required && !e.seen) {
      throw std::invalid_argument("missing required option --" + e.name);
    }
  }
  return true;
}

std::string Options::Help() const {
  std::ostringstream out;
  out << "usage: treemorph " << command_ << " [options]\n\n"
      << description_ << "\n\noptions:\n";
  for (const auto& e : entries_) {
    out << "  --" << e.name << (e.is_bool ? " [0|1]" : " VALUE");
    if (e.required) {
      out << "  (required)";
    } else if (!e.default_text.empty()) {
      out << "  (default: " << e.default_text << ")";
    }
    out << "\n      " << e.help << "\n";
  }
  return out.str();
}

int RunGuarded(const std::string& command, const std::function<int()>& body) {
  try {
    return body();
  } catch (const InputError& e) {
    std::cerr << "error: " << e.what() << std::endl;
    return 1;
  } catch (const std::invalid_argument& e) {
    std::cerr << "error: " << e.what() << " (see: treemorph " << command
              << " --help)" << std::endl;
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "error: " << command << ": " << e.what() << std::endl;
    return 1;
  }
}

}  // namespace treemorph::cli
