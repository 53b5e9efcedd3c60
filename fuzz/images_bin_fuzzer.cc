// libFuzzer harness: COLMAP 3.8 images.bin (colmap_ext/model_io.h), the
// fuzzed bytes as images.bin of a model folder whose other two files are empty
// models; the model read is then summarised (ComputeModelStats: every track
// element looked up) and written back.
#include "fuzz/model_fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  treemorph::fuzz::FuzzModelFile("images.bin", data, size);
  return 0;
}
