// libFuzzer harness: a side's semantics.json (semantic/semantic_objects.h,
// ParseSideSemantics), parsed from the bytes and serialised back.
#include "fuzz/fuzz_util.h"
#include "semantic/semantic_objects.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace treemorph;
  fuzz::ExpectOnlyInputError([&] {
    const SideSemantics s =
        ParseSideSemantics(fuzz::AsString(data, size), "semantics.json");
    (void)SideSemanticsToJson(s);
  });
  return 0;
}
