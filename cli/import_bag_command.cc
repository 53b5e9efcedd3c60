// treemorph import_bag: a RealSense .bag recording (librealsense's layout
// or realsense-ros topics) into one side of a row dataset
// (recording/bag_import.h, docs/row-format.md).

#include <cstdio>
#include <iostream>
#include <string>

#include "cli/command_registry.h"
#include "cli/options.h"
#include "recording/bag_import.h"

namespace treemorph::cli {
namespace {

std::string CameraText(const CameraIntrinsics& c) {
  std::string s = std::string(c.info().name) + " " + std::to_string(c.width) +
                  "x" + std::to_string(c.height) + " [";
  for (size_t i = 0; i < c.params.size(); ++i) {
    char buf[32];
    std::snprintf(buf, sizeof(buf), "%s%.6g", i ? " " : "", c.params[i]);
    s += buf;
  }
  return s + "]";
}

int RunImportBag(int argc, char** argv) {
  recording::ImportBagOptions o;
  Options options(
      "import_bag",
      "Imports a RealSense recording (.bag from RealSense Viewer / "
      "rs-record, or `rosbag record` of realsense-ros) as ROW/SIDE: "
      "colour PNGs, 16-bit depth PNGs registered to colour, and "
      "ROW/rig.json from the bag's camera infos and extrinsics. "
      "Ends with validate_row's checks of what it wrote.");
  options.AddRequired("bag", &o.bag_path, "the .bag file");
  options.AddRequired("row_path", &o.row_path,
                      "row folder to write into (ROW/SIDE/, ROW/rig.json)");
  options.Add("side", &o.side, "front | back");
  options.Add("color_topic", &o.color_topic,
              "colour image topic (default: found by layout)");
  options.Add("depth_topic", &o.depth_topic,
              "depth image topic (default: found by layout; a topic containing "
              "aligned_depth_to_color is taken as registered already)");
  options.Add(
      "every", &o.every,
      "keep every N-th colour frame (SfM needs overlap, not 30 fps: 3-6)");
  options.Add("min_motion_m", &o.min_motion_m,
              "instead of --every: keep a frame each time the camera has moved "
              "this far "
              "(metres, from the frames themselves: ORB + PnP on the "
              "registered depth)");
  options.Add("start_s", &o.start_s,
              "skip the colour frames before this time (seconds from the first "
              "colour frame)");
  options.Add("end_s", &o.end_s,
              "skip the colour frames after this time (< 0: to the end)");
  options.Add("max_pair_gap_s", &o.max_pair_gap_s,
              "a colour frame whose nearest depth frame is farther away in "
              "time is skipped");
  options.Add("depth_scale", &o.depth_scale,
              "metres per depth unit (0: the bag's depth units, else 0.001)");
  options.Add("overwrite", &o.overwrite,
              "replace the frames of an existing ROW/SIDE");
  return RunGuarded("import_bag", [&]() -> int {
    if (!options.Parse(argc, argv)) return 0;
    o.progress = [](const std::string& line) {
      std::cout << line << std::endl;
    };
    const recording::ImportBagReport r = recording::ImportBag(o);
    std::printf("bag: %s (%s layout)\n", o.bag_path.c_str(), r.layout.c_str());
    std::printf("colour: %s, %d frames; depth: %s, %d frames (%s)\n",
                r.color_topic.c_str(), r.color_frames, r.depth_topic.c_str(),
                r.depth_frames,
                r.registered ? "registered to colour here"
                             : "already aligned to colour");
    std::printf(
        "pairing: %d colour frames in the time window, colour-depth gap mean "
        "%.1f ms, "
        "median %.1f ms, max %.1f ms; %d skipped (gap > %.0f ms)\n",
        r.candidates, 1e3 * r.gap_mean_s, 1e3 * r.gap_median_s,
        1e3 * r.gap_max_s, r.skipped_gap, 1e3 * o.max_pair_gap_s);
    if (o.min_motion_m > 0) {
      std::printf(
          "selection: a frame every %.3f m of camera motion (%d kept because "
          "the "
          "motion could not be measured)\n",
          o.min_motion_m, r.motion_failures);
    } else {
      std::printf("selection: 1 of every %d paired frames\n", o.every);
    }
    std::printf("rig.json: color %s", CameraText(r.rig.color).c_str());
    if (r.rig.has_ir) std::printf(", ir %s", CameraText(r.rig.ir).c_str());
    const Eigen::Vector3d t = r.rig.ir_from_color.translation;
    std::printf(", ir_from_color t = (%.4f, %.4f, %.4f) m, depth_scale %g m",
                t.x(), t.y(), t.z(), r.rig.depth_scale);
    if (r.rig.stereo_baseline_m)
      std::printf(", baseline %.4f m", *r.rig.stereo_baseline_m);
    if (r.rig.fps) std::printf(", fps %.2f", *r.rig.fps);
    std::printf("\n");
    for (const std::string& n : r.notes) std::printf("note: %s\n", n.c_str());
    std::printf("wrote %d frames to %s/%s in %.1f s\n", r.written,
                o.row_path.c_str(), o.side.c_str(), r.seconds);
    std::printf(
        "time: scan %.1f s, read and decode %.1f s, registration %.1f s, "
        "motion %.1f s, "
        "PNG %.1f s, checks %.1f s\n",
        r.seconds_scan, r.seconds_decode, r.seconds_register, r.seconds_motion,
        r.seconds_write, r.seconds_check);
    std::printf("%s\nok\n", r.validation.c_str());
    return 0;
  });
}

}  // namespace

TREEMORPH_REGISTER_COMMAND("import_bag",
                           "a RealSense .bag recording into one side of a row",
                           RunImportBag);

}  // namespace treemorph::cli
