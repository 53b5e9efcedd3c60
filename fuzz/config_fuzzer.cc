// libFuzzer harness: config.json of `treemorph synth --config`
// (synth/synth_config.h, ParseConfigJson over the default configuration),
// parsed from the bytes and serialised back.
#include "fuzz/fuzz_util.h"
#include "synth/synth_config.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace treemorph;
  fuzz::ExpectOnlyInputError([&] {
    const synth::SynthConfig config = synth::ParseConfigJson(
        fuzz::AsString(data, size), "config.json", synth::SynthConfig());
    (void)synth::ConfigToJson(config);
  });
  return 0;
}
