// libFuzzer harness: PLY point clouds and meshes (morphology/ply_io.h,
// ReadPointCloudPly and ReadMeshPly), the bytes written to a .ply file.
#include "fuzz/fuzz_util.h"
#include "morphology/ply_io.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace treemorph;
  const std::string path = fuzz::WriteScratchFile("cloud.ply", data, size);
  fuzz::ExpectOnlyInputError([&] { (void)ReadPointCloudPly(path); });
  fuzz::ExpectOnlyInputError([&] { (void)ReadMeshPly(path); });
  return 0;
}
