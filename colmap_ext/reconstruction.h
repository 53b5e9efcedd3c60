#pragma once

// An in-memory COLMAP 3.8 sparse model (cameras, images, points3D), a
// faithful mirror of the files: values and file order are kept exactly, so
// that reading and writing a .bin model is byte-identical. Image poses are
// cam_from_world; 2D points are in COLMAP's pixel convention (top-left pixel
// centre at 0.5, 0.5), as in the files. Convert with pixel_convention.h.

#include <cstdint>
#include <limits>
#include <string>
#include <unordered_map>
#include <vector>

#include "colmap_ext/camera_models.h"
#include "colmap_ext/geometry.h"

namespace treemorph {

using camera_t = uint32_t;
using image_t = uint32_t;
using point2D_t = uint32_t;
using point3D_t = uint64_t;
inline constexpr point3D_t kInvalidPoint3DId =
    std::numeric_limits<point3D_t>::max();

struct ModelCamera {
  camera_t camera_id = 0;
  int model_id = 1;  // COLMAP model id, see camera_models.h
  uint64_t width = 0;
  uint64_t height = 0;
  std::vector<double> params;  // COLMAP convention (principal point + 0.5)
};

struct ModelPoint2D {
  Eigen::Vector2d xy = Eigen::Vector2d::Zero();  // COLMAP pixel convention
  point3D_t point3D_id = kInvalidPoint3DId;
};

struct ModelImage {
  image_t image_id = 0;
  Rigid3d cam_from_world;
  camera_t camera_id = 0;
  std::string name;
  std::vector<ModelPoint2D> points2D;
};

struct TrackElement {
  image_t image_id = 0;
  point2D_t point2D_idx = 0;
};

struct ModelPoint3D {
  point3D_t point3D_id = 0;
  Eigen::Vector3d xyz = Eigen::Vector3d::Zero();
  uint8_t rgb[3] = {0, 0, 0};
  double error = -1.0;
  std::vector<TrackElement> track;
};

// Items are kept in file order; the maps give id -> index. Call Reindex()
// after adding, removing or renumbering items (the readers do): the Find*
// functions stay correct without it but fall back to a linear search. On
// duplicate ids or names the first item wins (the readers reject them).
class Reconstruction {
 public:
  std::vector<ModelCamera> cameras;
  std::vector<ModelImage> images;
  std::vector<ModelPoint3D> points3D;

  // Rebuild the id -> index maps after editing the vectors.
  void Reindex();

  const ModelCamera* FindCamera(camera_t id) const;
  const ModelImage* FindImage(image_t id) const;
  const ModelImage* FindImageByName(const std::string& name) const;
  const ModelPoint3D* FindPoint3D(point3D_t id) const;
  ModelCamera* FindCamera(camera_t id);
  ModelImage* FindImage(image_t id);
  ModelPoint3D* FindPoint3D(point3D_t id);

  // Image names in file order.
  std::vector<std::string> ImageNames() const;

  // Camera centre of image `id` in the model's world frame (model units):
  // c = -R^T t for cam_from_world = (R, t). Throws std::out_of_range for an
  // unknown image id.
  Eigen::Vector3d ProjectionCenter(image_t id) const;

  // world_from_camera (the inverse of the stored cam_from_world) of every
  // image, keyed by image id.
  std::unordered_map<image_t, Rigid3d> WorldFromCameras() const;

 private:
  std::unordered_map<camera_t, size_t> camera_index_;
  std::unordered_map<image_t, size_t> image_index_;
  std::unordered_map<std::string, size_t> image_name_index_;
  std::unordered_map<point3D_t, size_t> point3D_index_;
};

}  // namespace treemorph
