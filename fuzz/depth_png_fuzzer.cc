// libFuzzer harness: the depth PNG loader (colmap_ext/row_dataset.h,
// ReadImageHeader and ReadDepthPng), the bytes written to a .png file.
// The PNG decoding itself is Debian's libpng through OpenCV (not
// instrumented: no coverage feedback inside it, but ASan still sees the
// buffers it returns).
#include "colmap_ext/row_dataset.h"
#include "fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace treemorph;
  const std::string path = fuzz::WriteScratchFile("depth/000000.png", data, size);
  fuzz::ExpectOnlyInputError([&] { (void)ReadImageHeader(path); });
  fuzz::ExpectOnlyInputError([&] { (void)ReadDepthPng(path, 0.001); });
  fuzz::ExpectOnlyInputError(
      [&] { (void)ReadDepthPng(path, 0.001, cv::Size(64, 48)); });
  return 0;
}
