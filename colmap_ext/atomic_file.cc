#include "colmap_ext/atomic_file.h"

#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "colmap_ext/error.h"

namespace treemorph {
namespace fs = std::filesystem;

namespace {

std::string TemporarySibling(const std::string& path) {
  static std::atomic<unsigned> counter{0};
  const fs::path p(path);
  std::ostringstream name;
  name << "." << p.filename().string() << ".tmp." << ::getpid() << "."
       << counter++;
  return (p.parent_path() / name.str()).string();
}

}  // namespace

void WriteFileAtomically(const std::string& path,
                         const std::function<void(std::ostream&)>& write,
                         bool binary) {
  const fs::path parent = fs::path(path).parent_path();
  if (!parent.empty() && !fs::is_directory(parent)) {
    throw InputError(path, "folder " + parent.string() + " does not exist");
  }
  const std::string tmp = TemporarySibling(path);
  try {
    {
      std::ofstream out(tmp, binary ? std::ios::binary | std::ios::trunc
                                    : std::ios::trunc);
      if (!out) throw InputError(path, "cannot open for writing: " +
                                           std::string(std::strerror(errno)));
      write(out);
      out.flush();
      if (!out) throw InputError(path, "write failed");
    }
    std::error_code ec;
    fs::rename(tmp, path, ec);
    if (ec) throw InputError(path, "cannot replace file: " + ec.message());
  } catch (...) {
    std::error_code ignored;
    fs::remove(tmp, ignored);
    throw;
  }
}

void WriteStringAtomically(const std::string& path,
                           const std::string& contents) {
  WriteFileAtomically(path, [&](std::ostream& out) { out << contents; });
}

std::string ReadFileToString(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    throw InputError(path, fs::exists(path) ? "cannot be read"
                                            : "file does not exist");
  }
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

void WriteFolderAtomically(
    const std::string& path,
    const std::function<void(const std::string&)>& write) {
  const fs::path target = fs::absolute(path);
  const fs::path parent = target.parent_path();
  std::error_code ec;
  fs::create_directories(parent, ec);
  if (ec) throw InputError(path, "cannot create folder: " + ec.message());
  const std::string tmp = TemporarySibling(target.string());
  const std::string old = tmp + ".old";
  try {
    fs::create_directories(tmp);
    write(tmp);
    if (fs::exists(target)) fs::rename(target, old);
    fs::rename(tmp, target);
    fs::remove_all(old, ec);
  } catch (const fs::filesystem_error& e) {
    fs::remove_all(tmp, ec);
    if (!fs::exists(target) && fs::exists(old)) fs::rename(old, target, ec);
    throw InputError(path, std::string("cannot write folder: ") + e.what());
  } catch (...) {
    fs::remove_all(tmp, ec);
    if (!fs::exists(target) && fs::exists(old)) fs::rename(old, target, ec);
    throw;
  }
}

}  // namespace treemorph
