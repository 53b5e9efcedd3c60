#include "colmap_ext/reconstruction.h"

#include <stdexcept>

namespace treemorph {

namespace {

camera_t IdOf(const ModelCamera& c) { return c.camera_id; }
image_t IdOf(const ModelImage& i) { return i.image_id; }
point3D_t IdOf(const ModelPoint3D& p) { return p.point3D_id; }

// Uses the index when it is current for `key`; falls back to a linear search
// when the vectors were edited without Reindex().
template <typename Map, typename Vector, typename Key, typename GetKey>
auto* FindIn(const Map& index, Vector& items, const Key& key, GetKey get_key) {
  using Pointer = decltype(&items[0]);
  const auto it = index.find(key);
  if (it != index.end() && it->second < items.size() &&
      get_key(items[it->second]) == key) {
    return &items[it->second];
  }
  for (auto& item : items) {
    if (get_key(item) == key) return static_cast<Pointer>(&item);
  }
  return static_cast<Pointer>(nullptr);
}

const auto kById = [](const auto& item) { return IdOf(item); };
const auto kByName = [](const ModelImage& image) -> const std::string& {
  return image.name;
};

}  // namespace

void Reconstruction::Reindex() {
  camera_index_.clear();
  image_index_.clear();
  image_name_index_.clear();
  point3D_index_.clear();
  camera_index_.reserve(cameras.size());
  image_index_.reserve(images.size());
  image_name_index_.reserve(images.size());
  point3D_index_.reserve(points3D.size());
  for (size_t i = 0; i < cameras.size(); ++i) {
    camera_index_.emplace(cameras[i].camera_id, i);
  }
  for (size_t i = 0; i < images.size(); ++i) {
    image_index_.emplace(images[i].image_id, i);
    image_name_index_.emplace(images[i].name, i);
  }
  for (size_t i = 0; i < points3D.size(); ++i) {
    point3D_index_.emplace(points3D[i].point3D_id, i);
  }
}

const ModelCamera* Reconstruction::FindCamera(camera_t id) const {
  return FindIn(camera_index_, cameras, id, kById);
}
const ModelImage* Reconstruction::FindImage(image_t id) const {
  return FindIn(image_index_, images, id, kById);
}
const ModelImage* Reconstruction::FindImageByName(
    const std::string& name) const {
  return FindIn(image_name_index_, images, name, kByName);
}
const ModelPoint3D* Reconstruction::FindPoint3D(point3D_t id) const {
  return FindIn(point3D_index_, points3D, id, kById);
}
ModelCamera* Reconstruction::FindCamera(camera_t id) {
  return FindIn(camera_index_, cameras, id, kById);
}
ModelImage* Reconstruction::FindImage(image_t id) {
  return FindIn(image_index_, images, id, kById);
}
ModelPoint3D* Reconstruction::FindPoint3D(point3D_t id) {
  return FindIn(point3D_index_, points3D, id, kById);
}

std::vector<std::string> Reconstruction::ImageNames() const {
  std::vector<std::string> names;
  names.reserve(images.size());
  for (const ModelImage& image : images) names.push_back(image.name);
  return names;
}

Eigen::Vector3d Reconstruction::ProjectionCenter(image_t id) const {
  const ModelImage* image = FindImage(id);
  if (image == nullptr) {
    throw std::out_of_range("no image with id " + std::to_string(id));
  }
  return image->cam_from_world.Inverse().translation;
}

std::unordered_map<image_t, Rigid3d> Reconstruction::WorldFromCameras() const {
  std::unordered_map<image_t, Rigid3d> world_from_cams;
  world_from_cams.reserve(images.size());
  for (const ModelImage& image : images) {
    world_from_cams.emplace(image.image_id, image.cam_from_world.Inverse());
  }
  return world_from_cams;
}

}  // namespace treemorph
