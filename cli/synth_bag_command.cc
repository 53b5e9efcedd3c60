// treemorph synth_bag: a synthetic RealSense-style .bag with known cameras
// (recording/synthetic_bag.h), for trying import_bag and for its benchmark.

#include <chrono>
#include <cstdio>
#include <string>

#include "cli/command_registry.h"
#include "cli/options.h"
#include "recording/synthetic_bag.h"

namespace treemorph::cli {
namespace {

int RunSynthBag(int argc, char** argv) {
  recording::SyntheticBagOptions o;
  std::string output, layout = "librealsense";
  Options options("synth_bag",
                  "Writes a synthetic RGB-D recording (ground, wall, trunks; "
                  "colour 640x480 and unaligned depth from a second camera) "
                  "as a ROS1 .bag in librealsense's or realsense-ros' layout.");
  options.AddRequired("output", &output, ".bag file to write");
  options.Add("layout", &layout, "librealsense | realsense-ros");
  options.Add("num_frames", &o.num_frames, "colour frames");
  options.Add("fps", &o.fps, "frame rate");
  options.Add("speed_mps", &o.speed_mps, "camera speed along the row");
  options.Add("color_encoding", &o.color_encoding,
              "rgb8 | bgr8 | rgba8 | bgra8 | yuyv | yuv422");
  options.Add("aligned_depth", &o.aligned_depth,
              "realsense-ros: aligned_depth_to_color instead of raw depth");
  options.Add("compression", &o.compression, "none | lz4 | bz2");
  return RunGuarded("synth_bag", [&]() -> int {
    if (!options.Parse(argc, argv)) return 0;
    if (layout == "librealsense")
      o.layout = recording::BagLayout::kLibrealsense;
    else if (layout == "realsense-ros")
      o.layout = recording::BagLayout::kRealsenseRos;
    else
      throw std::invalid_argument(
          "--layout must be librealsense or realsense-ros");
    const auto start = std::chrono::steady_clock::now();
    recording::WriteSyntheticBag(output, o);
    std::printf(
        "wrote %s: %d frames (%s) in %.1f s\n", output.c_str(), o.num_frames,
        layout.c_str(),
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
            .count());
    return 0;
  });
}

}  // namespace

TREEMORPH_REGISTER_COMMAND(
    "synth_bag", "write a synthetic RealSense-style .bag (tests, benchmark)",
    RunSynthBag);

}  // namespace treemorph::cli
