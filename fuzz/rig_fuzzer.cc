// libFuzzer harness: rig.json (colmap_ext/rig.h), parsed from the bytes and
// serialised back.
#include "colmap_ext/rig.h"
#include "fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace treemorph;
  fuzz::ExpectOnlyInputError([&] {
    const Rig rig = ParseRig(fuzz::AsString(data, size), "rig.json");
    (void)RigToJson(rig);
  });
  return 0;
}
