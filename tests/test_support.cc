#include "tests/test_support.h"

#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <random>
#include <stdexcept>

namespace treemorph::test {
namespace fs = std::filesystem;

TempDir::TempDir(const std::string& prefix) {
  std::random_device rd;
  for (int attempt = 0; attempt < 100; ++attempt) {
    const fs::path p = fs::temp_directory_path() /
                       (prefix + "_" + std::to_string(::getpid()) + "_" +
                        std::to_string(rd()));
    std::error_code ec;
    if (fs::create_directory(p, ec)) {
      path_ = p.string();
      return;
    }
  }
  throw std::runtime_error("cannot create a temporary folder");
}

TempDir::~TempDir() {
  if (std::getenv("TREEMORPH_KEEP_TEST_DIRS")) return;
  std::error_code ec;
  fs::remove_all(path_, ec);
}

std::string SourceDir() { return TREEMORPH_SOURCE_DIR; }
std::string BinaryDir() { return TREEMORPH_BINARY_DIR; }
std::string TreemorphExecutable() { return BinaryDir() + "/treemorph"; }
std::string ColmapExecutable() { return COLMAP_EXECUTABLE; }

std::optional<std::string> RealDataDir() {
  std::vector<fs::path> candidates;
  if (const char* env = std::getenv("TREEMORPH_SHARED_DIR")) {
    candidates.push_back(fs::path(env) / "data" / "real");
  }
  candidates.push_back(fs::path(SourceDir()).parent_path() / "shared" /
                       "data" / "real");
  for (const auto& c : candidates) {
    if (fs::is_directory(c)) return fs::canonical(c).string();
  }
  return std::nullopt;
}

CommandResult RunCommand(const std::string& command_line) {
  CommandResult result;
  const std::string full = "GLOG_logtostderr=1 " + command_line + " 2>&1";
  FILE* pipe = ::popen(full.c_str(), "r");
  if (!pipe) return result;
  std::array<char, 4096> buffer;
  size_t n;
  while ((n = std::fread(buffer.data(), 1, buffer.size(), pipe)) > 0) {
    result.output.append(buffer.data(), n);
  }
  const int status = ::pclose(pipe);
  result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return result;
}

std::string ShellQuote(const std::string& s) {
  std::string out = "'";
  for (char c : s) {
    if (c == '\'') {
      out += "'\\''";
    } else {
      out += c;
    }
  }
  return out + "'";
}

}  // namespace treemorph::test
