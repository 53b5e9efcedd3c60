// libFuzzer harness: PCD point clouds, DATA ascii, binary and
// binary_compressed (colmap_ext/pcd_io.h, ReadPcd), the bytes written to a
// .pcd file.
#include "colmap_ext/pcd_io.h"
#include "fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace treemorph;
  const std::string path = fuzz::WriteScratchFile("cloud.pcd", data, size);
  fuzz::ExpectOnlyInputError([&] { (void)ReadPcd(path); });
  return 0;
}
