#pragma once

#include <functional>
#include <string>

namespace treemorph {

// Writes a file atomically: `write` fills a temporary file beside `path`
// (same folder, so the final rename cannot cross file systems); on success it
// is flushed and renamed over `path`; on any exception the temporary file is
// removed and `path` is left as it was. Throws InputError naming `path` when
// the folder cannot be written.
void WriteFileAtomically(const std::string& path,
                         const std::function<void(std::ostream&)>& write,
                         bool binary = true);

// Convenience: atomically writes `contents` to `path`.
void WriteStringAtomically(const std::string& path,
                           const std::string& contents);

// Reads a whole file; throws InputError naming `path` if it cannot be read.
std::string ReadFileToString(const std::string& path);

// Atomically replaces folder `path` with the contents that `write` puts into
// a temporary sibling folder (passed as the argument). Used for COLMAP model
// folders, so that a half-written model never replaces a good one.
void WriteFolderAtomically(const std::string& path,
                           const std::function<void(const std::string&)>& write);

}  // namespace treemorph
