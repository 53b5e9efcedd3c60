#pragma once

// Shared by the libFuzzer harnesses in fuzz/ (see fuzz/README.md).
//
//  * A reader may reject its input only with treemorph::InputError (the
//    one-line "error: FILE: problem" of the CLI). Any other exception escapes
//    the harness, and libFuzzer reports it as a crash (uncaught exception ->
//    abort): a finding, like a sanitizer report or a timeout.
//  * Readers that take a path get the bytes written to a file in a
//    per-process temporary folder (created once, removed at exit).

#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include "colmap_ext/error.h"

namespace treemorph::fuzz {

// The per-process scratch folder ($TMPDIR or /tmp).
inline const std::filesystem::path& ScratchDir() {
  static const std::filesystem::path dir = [] {
    const char* tmp = std::getenv("TMPDIR");
    std::string pattern =
        std::string(tmp != nullptr && *tmp ? tmp : "/tmp") +
        "/treemorph_fuzz_XXXXXX";
    if (mkdtemp(pattern.data()) == nullptr) {
      std::perror("mkdtemp");
      std::abort();
    }
    std::filesystem::path p(pattern);
    static struct Remover {
      std::filesystem::path p;
      ~Remover() {
        std::error_code ec;
        std::filesystem::remove_all(p, ec);
      }
    } remover{p};
    return p;
  }();
  return dir;
}

// Writes `data` to ScratchDir()/name (replacing it) and returns the path.
inline std::string WriteScratchFile(const std::string& name,
                                    const uint8_t* data, size_t size) {
  const std::filesystem::path path = ScratchDir() / name;
  std::filesystem::create_directories(path.parent_path());
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(data),
            static_cast<std::streamsize>(size));
  out.close();
  if (!out) {
    std::perror("write");
    std::abort();
  }
  return path.string();
}

inline std::string AsString(const uint8_t* data, size_t size) {
  return std::string(reinterpret_cast<const char*>(data), size);
}

// Runs `read`; InputError is the expected rejection, anything else escapes.
template <typename F>
void ExpectOnlyInputError(F&& read) {
  try {
    read();
  } catch (const InputError& e) {
    // The message must name the problem (and, for files, the file).
    if (e.problem().empty()) std::abort();
  }
}

}  // namespace treemorph::fuzz
