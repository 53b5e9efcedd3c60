// libFuzzer harness: COCO instance JSON (semantic/annotation_io.h,
// ReadCocoAnnotations), the bytes written to a .json file.
#include "fuzz/fuzz_util.h"
#include "semantic/annotation_io.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace treemorph;
  const std::string path = fuzz::WriteScratchFile("coco.json", data, size);
  fuzz::ExpectOnlyInputError([&] { (void)ReadCocoAnnotations(path); });
  return 0;
}
