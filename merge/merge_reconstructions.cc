#include "merge/merge_reconstructions.h"

#include <unordered_map>

namespace treemorph {

Reconstruction MergeReconstructions(
    const Reconstruction& front, const Reconstruction& back,
    const MergeReconstructionsOptions& options) {
  Reconstruction out;
  camera_t next_camera = 1;
  image_t next_image = 1;
  point3D_t next_point = 1;
  for (int side = 0; side < 2; ++side) {
    const Reconstruction& rec = side == 0 ? front : back;
    const std::string& prefix =
        side == 0 ? options.front_prefix : options.back_prefix;
    std::unordered_map<camera_t, camera_t> camera_map;
    std::unordered_map<image_t, image_t> image_map;
    std::unordered_map<point3D_t, point3D_t> point_map;
    for (const auto& c : rec.cameras) {
      ModelCamera nc = c;
      nc.camera_id = next_camera++;
      camera_map[c.camera_id] = nc.camera_id;
      out.cameras.push_back(nc);
    }
    for (const auto& im : rec.images) image_map[im.image_id] = next_image++;
    for (const auto& p : rec.points3D) point_map[p.point3D_id] = next_point++;
    for (const auto& im : rec.images) {
      ModelImage ni = im;
      ni.image_id = image_map.at(im.image_id);
      auto cam = camera_map.find(im.camera_id);
      ni.camera_id = cam != camera_map.end() ? cam->second : 0;
      ni.name = prefix + im.name;
      for (auto& p2 : ni.points2D) {
        if (p2.point3D_id == kInvalidPoint3DId) continue;
        auto it = point_map.find(p2.point3D_id);
        p2.point3D_id = it != point_map.end() ? it->second : kInvalidPoint3DId;
      }
      out.images.push_back(std::move(ni));
    }
    for (const auto& p : rec.points3D) {
      ModelPoint3D np = p;
      np.point3D_id = point_map.at(p.point3D_id);
      np.track.clear();
      for (const auto& el : p.track) {
        auto it = image_map.find(el.image_id);
        if (it == image_map.end()) continue;
        np.track.push_back({it->second, el.point2D_idx});
      }
      out.points3D.push_back(std::move(np));
    }
  }
  out.Reindex();
  return out;
}

}  // namespace treemorph
