// libFuzzer harness: a LabelMe annotation file (colmap_ext/labelme.h), parsed
// from the bytes and serialised back; then the same bytes as a LabelMe
// source of import_annotations (semantic/annotation_io.h,
// ReadAnnotationSource on a .json file holding "shapes").
#include "colmap_ext/labelme.h"
#include "fuzz/fuzz_util.h"
#include "semantic/annotation_io.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace treemorph;
  fuzz::ExpectOnlyInputError([&] {
    const LabelMeFile file =
        ParseLabelMe(fuzz::AsString(data, size), "frame.json");
    (void)LabelMeToJson(file);
  });
  const std::string path = fuzz::WriteScratchFile("labelme/frame.json", data, size);
  fuzz::ExpectOnlyInputError([&] { (void)ReadAnnotationSource(path); });
  return 0;
}
