#pragma once

// The six COLMAP model harnesses (fuzz/*_{bin,txt}_fuzzer.cc): one file of a
// model folder fuzzed, the other two empty models of the same format.

#include <cstring>
#include <stdexcept>
#include <string>

#include "colmap_ext/model_io.h"
#include "fuzz/fuzz_util.h"

namespace treemorph::fuzz {

inline void FuzzModelFile(const std::string& fuzzed, const uint8_t* data,
                          size_t size) {
  const bool binary = fuzzed.size() > 4 &&
                      fuzzed.compare(fuzzed.size() - 4, 4, ".bin") == 0;
  const char* names[3] = {"cameras", "images", "points3D"};
  const uint8_t empty_bin[8] = {0, 0, 0, 0, 0, 0, 0, 0};
  static bool others_written = false;  // the two empty files, once
  for (const char* n : names) {
    const std::string file = std::string("model/") + n + (binary ? ".bin" : ".txt");
    if (file == "model/" + fuzzed) {
      WriteScratchFile(file, data, size);
    } else if (!others_written) {
      WriteScratchFile(file, empty_bin, binary ? sizeof(empty_bin) : 0);
    }
  }
  others_written = true;
  const std::string folder = (ScratchDir() / "model").string();
  ExpectOnlyInputError([&] {
    const Reconstruction rec =
        binary ? ReadBinaryModel(folder) : ReadTextModel(folder);
    const ModelStats stats = ComputeModelStats(rec);
    (void)stats;
    // Whatever was read serialises again (binary always; text may refuse
    // an image name with a space, with InputError).
    if (binary) {
      (void)SerializeCamerasBinary(rec);
      (void)SerializeImagesBinary(rec);
      (void)SerializePoints3DBinary(rec);
    } else {
      // The text serialisers refuse, by contract, an image name the text
      // format cannot hold with std::invalid_argument (WriteTextModel turns
      // it into InputError); the reader accepts more (a name with \v or
      // \f inside is one field).
      try {
        (void)SerializeCamerasText(rec);
        (void)SerializeImagesText(rec);
        (void)SerializePoints3DText(rec);
      } catch (const std::invalid_argument&) {
      }
    }
  });
}

}  // namespace treemorph::fuzz
