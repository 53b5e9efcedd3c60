// libFuzzer harness: the colour image loader (colmap_ext/row_dataset.h,
// ReadImageHeader and ReadColorImage), the bytes written to a .png file.
// Decoding is Debian's libpng through OpenCV (not instrumented).
#include "colmap_ext/row_dataset.h"
#include "fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace treemorph;
  const std::string path = fuzz::WriteScratchFile("color/000000.png", data, size);
  fuzz::ExpectOnlyInputError([&] { (void)ReadImageHeader(path); });
  fuzz::ExpectOnlyInputError([&] { (void)ReadColorImage(path); });
  fuzz::ExpectOnlyInputError(
      [&] { (void)ReadColorImage(path, cv::Size(64, 48)); });
  return 0;
}
