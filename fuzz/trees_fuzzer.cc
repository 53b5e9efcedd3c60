// libFuzzer harness: trees.json, the per-tree input of measure_trees
// (morphology/tree_inputs.h, ParseTreeInputs), parsed from the bytes and
// serialised back.
#include "fuzz/fuzz_util.h"
#include "morphology/tree_inputs.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace treemorph;
  fuzz::ExpectOnlyInputError([&] {
    const std::vector<TreeInput> trees =
        ParseTreeInputs(fuzz::AsString(data, size), "trees.json");
    (void)TreeInputsToJson(trees);
  });
  return 0;
}
