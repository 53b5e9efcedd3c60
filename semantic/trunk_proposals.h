#pragma once

// Automatic trunk and ground annotations (beyond the paper).
//
// Why: the pipeline's trunk cylinders and local grounds (extract_semantics)
// start from LabelMe "trunk:<id>" polygons and "ground:<id>" rectangles a
// person draws in 3-4 colour frames per tree and side. When the trunks have
// been detected in 3D (a cylinder per tree in the side's metric world
// frame), ProposeTrunkAnnotations draws those shapes the way a careful
// person does (and as synth/generator.cc draws its "human" annotations from
// ground truth, without the random jitter), so that the pipeline runs
// unchanged and the user can open and correct the files in LabelMe.
//
// Geometry, per tree (base b on the local ground, unit axis a pointing up,
// radius r, measurement height h, band half-height e) and posed frame
// (camera centre c):
//  1. Band quad: the cylinder's silhouette from c is two generator lines
//     (limbs), the tangent points of the planes through c containing a:
//     with w = (c - p) minus its component along a, d = |w|,
//     limb(s) = b + s a + (r^2 / d) w/d +- r sqrt(1 - r^2/d^2) (a x w/d).
//     The quad is the projection of the limbs at s = h - e and h + e,
//     ordered top-left, top-right, bottom-right, bottom-left in the image.
//  2. Candidate frame: the quad lies inside the image with image_border_px
//     to spare and the axis point at h projects within
//     max_center_offset_fraction of the half-width from the principal
//     point (|u - cx|). Only candidate frames' depth is read, each frame's
//     once (one pass over the frames for all trees).
//  3. Visibility: the pixel centres inside the quad, less
//     visibility_edge_inset of its width on either side (limb pixels are
//     mixed or missing in real depth), are cast as rays onto the cylinder;
//     a sample is visible when its measured depth is within
//     depth_tolerance_m of the ray's first intersection with the cylinder
//     (its front surface). A missing depth (0) is not visible. Leaves,
//     another trunk or a post in front lower the fraction; a frame is
//     usable when the fraction is >= min_visible_fraction over at least
//     min_visibility_samples samples.
//  4. Choice: usable frames ranked by |u - cx| (then frame index); a
//     greedy pass takes frames at least min_frame_separation frames from
//     and min_view_angle_separation_deg (angle between the directions
//     from the axis point at h to the camera centres) from every frame
//     taken, up to frames_per_tree; a second pass fills the remaining
//     places with the frame separation only (spread viewing angles are
//     preferred, not required).
//  5. Trunk polygon: the quad with its top and bottom edges extended by
//     margin_px at either end, along themselves (people, and synth, draw
//     3-7 px outside the silhouette; along the edges keeps the silhouette's
//     corners on them when the band is slanted in the image), the vertices
//     rounded outwards to 0.1 px and clamped to [0, W-1] x [0, H-1]: the
//     polygon contains the silhouette band.
//  6. Ground rectangle, in candidate frames: a patch of the local ground
//     plane (through b, normal ground_normal) with axes ey (towards the
//     camera: c - b projected onto the plane) and ex = ground_normal x ey,
//     spanning ex in [-ground_half_width_m, +ground_half_width_m] and ey in
//     [-ground_behind_m, +ground_front_m] (synth's GroundRectangle, its
//     mean values), sampled on a ground_grid x ground_grid grid. The
//     rectangle is the bounding box of the projected samples clipped to
//     the image and rounded to whole pixels; it is kept when both sides
//     are >= min_ground_box_px and at least min_ground_visible_fraction of
//     the samples projecting into the image have a depth within
//     depth_tolerance_m of the sample's depth. Ranked by |u - cx|, up to
//     ground_frames_per_tree frames, min_ground_frame_separation apart.
//
// Status of a tree: "ok" (>= min_frames_per_tree trunk frames),
// "few_frames" (1 .. min_frames_per_tree - 1: its shapes are written, the
// user should add frames), "not_visible" (none: no shape at all).
//
// Files: one LabelMeFile per frame holding any shape (several trees share
// a file), image size = the camera's, imagePath "../color/<stem>.png".
// Shapes are normal shapes (is_proposal = false: the pipeline fits them);
// the file-level LabelMe flags are {"treemorph_auto": true} so that a user
// or a tool can tell an automatic file from a hand-drawn one.
//
// WriteProposalFiles writes them into a folder of their own
// (WS/SIDE/annotations_auto/) and keeps user edits: LabelMe keeps a file's
// flags when the user saves it, so the flag alone does not say that a file
// is unedited. Each written file's FNV-1a 64 digest goes into
// DIR/.treemorph_auto_manifest; a *.json file counts as this tool's only
// when it has the flag AND its bytes match the manifest. Such files are
// overwritten or, when the new result has no file for their stem, removed
// (stale). Every other *.json file (no flag, edited, saved again by
// LabelMe, unparsable, no manifest) is the user's: it is never removed or
// overwritten, and the new result's file for that stem is not written
// (reported in kept_user). To have a stem regenerated, delete its file.

#include <Eigen/Core>
#include <functional>
#include <map>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "colmap_ext/camera_models.h"
#include "colmap_ext/geometry.h"
#include "colmap_ext/labelme.h"

namespace treemorph {

// One tree's trunk in the side's metric world frame.
struct DetectedTrunk {
  std::string tree_id;                              // "T-03" (IsValidTreeId)
  Eigen::Vector3d base = Eigen::Vector3d::Zero();   // axis point on the ground
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();  // unit, pointing up
  double radius_m = 0;                              // at the measurement height
  Eigen::Vector3d ground_normal = Eigen::Vector3d::UnitZ();  // unit, up
};

struct TrunkProposalOptions {
  // Band: [h - band_half_height_m, h + band_half_height_m] along the axis
  // above the base (the pipeline's extract_semantics.measurement_height_m).
  double measurement_height_m = 0.30;
  double band_half_height_m = 0.04;
  // Trunk frames.
  int frames_per_tree = 4;
  int min_frames_per_tree = 3;
  int min_frame_separation = 2;                // frame indices apart
  double min_view_angle_separation_deg = 4.0;  // preferred, see step 4
  double image_border_px = 3.0;
  double max_center_offset_fraction = 0.75;  // |u - cx| / (W / 2)
  // Visibility (step 3).
  double min_visible_fraction = 0.9;
  // RGB-D depth noise at 1-2 m is 0.5-1.5 cm (sigma = z^2 sigma_d / (f b))
  // and a detected trunk's surface is good to about 1 cm; leaves and twigs
  // in front of a trunk hang >= 5 cm off its bark, neighbouring trunks and
  // posts are decimetres away. 4 cm keeps the first and rejects the rest.
  double depth_tolerance_m = 0.04;
  double visibility_edge_inset = 0.1;  // of the band width, each side
  int min_visibility_samples = 30;
  // Polygon drawn this much wider than the silhouette on either side.
  double margin_px = 5.0;
  // Ground rectangles (step 6).
  double ground_half_width_m = 0.375;  // across the viewing direction
  double ground_behind_m = 0.375;      // beyond the base, away from camera
  double ground_front_m = 0.35;        // towards the camera
  int ground_grid = 9;
  double min_ground_box_px = 20.0;
  double min_ground_visible_fraction = 0.5;
  // A ground sample is seen when the measured surface on its ray stands
  // within [-ground_height_tolerance_m, ground_max_height_m] of the local
  // ground plane through the base: the plane misses the soil's undulation
  // and slope by a few cm over the patch, weeds stand up to ~0.2 m.
  double ground_height_tolerance_m = 0.1;
  double ground_max_height_m = 0.25;
  int ground_frames_per_tree = 2;  // 0 = no ground shapes
  int min_ground_frame_separation = 3;

  // Throws std::invalid_argument naming the bad field.
  void Check() const;
};

struct ProposalFrame {
  std::string stem;                          // "000123"
  std::optional<Rigid3d> world_from_camera;  // unposed frames are skipped
};

struct TrunkProposalResult {
  // Frame index (into the frames argument) -> its file.
  std::map<size_t, LabelMeFile> files;
  struct TreeReport {
    std::string tree_id;
    std::vector<std::string> trunk_stems, ground_stems;  // by frame index
    std::string status;        // "ok", "few_frames", "not_visible"
    int candidate_frames = 0;  // band inside the image (step 2)
    int visible_frames = 0;    // ... and visible (step 3)
  };
  std::vector<TreeReport> trees;  // in the order of the trunks argument
  int depth_frames_read = 0;      // calls of load_depth
};

// `load_depth(i)`: frame i's depth in metres (CV_32F, camera size, 0 = no
// measurement), or an empty Mat when the frame has none. Called at most once
// per frame, only for posed candidate frames. Throws std::invalid_argument
// for bad options, an invalid or duplicate tree id, a non-finite or zero
// axis / normal, an axis pointing away from the ground normal, a radius
// <= 0, a camera without size, or a depth of another size or type.
TrunkProposalResult ProposeTrunkAnnotations(
    const CameraIntrinsics& camera, const std::vector<ProposalFrame>& frames,
    const std::function<cv::Mat(size_t)>& load_depth,
    const std::vector<DetectedTrunk>& trunks,
    const TrunkProposalOptions& options);

// File-level flags of the files written by ProposeTrunkAnnotations.
inline constexpr char kTrunkProposalFlag[] = "treemorph_auto";
// True when a LabelMe file's flags_json has {"treemorph_auto": true}.
bool HasTrunkProposalFlag(const LabelMeFile& file);

struct ProposalWriteReport {
  std::vector<std::string> written;    // stems written (new or replaced)
  std::vector<std::string> removed;    // stale files of a previous run
  std::vector<std::string> kept_user;  // stems whose user file was kept
};

// Writes result.files into dir/<stem>.json (frames[i].stem for file i)
// atomically with WriteLabelMe, creating dir if needed, with the
// user-edit rule of the header comment; updates dir/.treemorph_auto_manifest
// (crash-safe: a file of this tool is never mistaken for a user's the next
// time, and a user's never for this tool's). Throws InputError when dir
// cannot be written, std::invalid_argument when a file index has no frame.
ProposalWriteReport WriteProposalFiles(const std::string& dir,
                                       const std::vector<ProposalFrame>& frames,
                                       const TrunkProposalResult& result);

}  // namespace treemorph
