#pragma once

#include <stdexcept>
#include <string>
#include <string_view>

namespace treemorph {

// Bad user input: a file, an option or an annotation that the toolkit must
// reject. The message always names the offending file (or option) first, so
// the command line can print it as one line: "error: <file>: <problem>".
class InputError : public std::runtime_error {
 public:
  InputError(const std::string& path, const std::string& problem)
      : std::runtime_error(path.empty() ? problem : path + ": " + problem),
        path_(path),
        problem_(problem) {}

  const std::string& path() const { return path_; }
  const std::string& problem() const { return problem_; }

 private:
  std::string path_;
  std::string problem_;
};

// Throws InputError(path, problem) when `condition` is false.
inline void RequireInput(bool condition, const std::string& path,
                         const std::string& problem) {
  if (!condition) throw InputError(path, problem);
}

// A bad option value: the Options::Check() convention. Throws
// std::invalid_argument("<options>.<field> <what>") when `ok` is false, e.g.
// RequireOption(n >= 1, "TsdfOptions", "num_threads", "must be >= 1") throws
// "TsdfOptions.num_threads must be >= 1".
inline void RequireOption(bool ok, std::string_view options,
                          std::string_view field, std::string_view what) {
  if (ok) return;
  std::string message(options);
  message.append(".").append(field).append(" ").append(what);
  throw std::invalid_argument(message);
}

}  // namespace treemorph
