#pragma once

// Reading and writing COLMAP 3.8 sparse models (cameras, images, points3D),
// binary and text, with every camera model id 0-10. Layouts:
// COLMAP's src/base/reconstruction.cc (Read/WriteBinary, Read/WriteText)
// and https://colmap.github.io/format.html ("Binary File Format", "Text
// Format").
//
//  * Values are kept exactly: quaternions are not normalised on read, items
//    stay in file order, so .bin -> Reconstruction -> .bin is byte-identical
//    and .txt -> Reconstruction -> .txt is value-identical (doubles are
//    written with 17 significant digits, as COLMAP does).
//  * Bad files never abort: every problem (missing or truncated file, a
//    count larger than the file can hold, an unknown camera model, a wrong
//    parameter count, a double space, a bad number, trailing bytes or
//    fields, duplicate ids or image names) throws InputError naming the file
//    (and, for text, the line number). Text lines are trimmed at both ends
//    as COLMAP does (COLMAP writes a trailing space after a point with an
//    empty track); inside a line every field is separated by exactly one
//    space and must be a complete number (COLMAP's std::stold would take
//    "1x" as 1; this reader rejects it).
//  * Writers put the three files into the folder atomically: all three are
//    fully written to temporary files first and then renamed, so a failed
//    write leaves the previous model untouched. Other files in the folder
//    are left alone.

#include <cstddef>
#include <string>

#include "colmap_ext/reconstruction.h"

namespace treemorph {

enum class ModelFormat { kBinary, kText };

// The format ReadModel would read from `path`: binary when cameras.bin,
// images.bin and points3D.bin all exist, otherwise text (as COLMAP).
ModelFormat DetectModelFormat(const std::string& path);

// Reads the model in folder `path` (format chosen as DetectModelFormat).
// Throws InputError when `path` is not a folder, a file is missing, or a
// file is malformed.
Reconstruction ReadModel(const std::string& path);
Reconstruction ReadBinaryModel(const std::string& path);
Reconstruction ReadTextModel(const std::string& path);

// Write `rec` into folder `path` (created if missing) as cameras/images/
// points3D .bin or .txt. Throws InputError naming the file when it cannot be
// written, or (text) when an image name cannot be stored in the text format
// (empty, or containing a space or a line break); nothing is replaced then.
void WriteBinaryModel(const std::string& path, const Reconstruction& rec);
void WriteTextModel(const std::string& path, const Reconstruction& rec);
void WriteModel(const std::string& path, const Reconstruction& rec,
                ModelFormat format);

// The individual files, for callers that need them (e.g. tests).
std::string SerializeCamerasBinary(const Reconstruction& rec);
std::string SerializeImagesBinary(const Reconstruction& rec);
std::string SerializePoints3DBinary(const Reconstruction& rec);
std::string SerializeCamerasText(const Reconstruction& rec);
std::string SerializeImagesText(const Reconstruction& rec);
std::string SerializePoints3DText(const Reconstruction& rec);

// Summary numbers of a model, with COLMAP's definitions (model_analyzer):
// every image of a model file is registered; an observation is a 2D point of
// an image that references a 3D point.
struct ModelStats {
  size_t num_cameras = 0;
  size_t num_images = 0;
  size_t num_registered_images = 0;
  size_t num_points3D = 0;
  size_t num_observations = 0;
  // num_observations / num_points3D (0 for no points).
  double mean_track_length = 0.0;
  // num_observations / num_registered_images (0 for no images).
  double mean_observations_per_image = 0.0;
  // Mean of the points' stored `error` field (pixels) over the points whose
  // error is not -1 (COLMAP's "Mean reprojection error"); 0 when none.
  double mean_reprojection_error_px = 0.0;
  size_t num_points_with_error = 0;
  // The same quantity recomputed from the poses and cameras: per point, the
  // mean over its track of |pi(K, cam_from_world * X) - x| in pixels
  // (ImageFromNormalized, COLMAP convention on both sides), then the mean
  // over the points with at least one projectable track element; 0 when
  // none.
  double recomputed_mean_reprojection_error_px = 0.0;
  // Track elements used for the recomputed error, and those that could not
  // be used (unknown image or camera, 2D index out of range, point behind
  // the camera).
  size_t num_reprojected_observations = 0;
  size_t num_unprojectable_observations = 0;
};

// Track elements are looked up by id (Reconstruction::Find*).
ModelStats ComputeModelStats(const Reconstruction& rec);

}  // namespace treemorph
