#pragma once

// Moving reconstructions and semantic objects between frames.
//
//  * TransformReconstruction: x' = T x for every point, cam_from_world' =
//    cam_from_world * T^-1 for every image (a rigid change of world frame).
//  * TransformSideSemantics: the fitted cylinders and planes (world frame)
//    follow T; observations are in camera coordinates and do not change.
//  * MoveSemanticsWithCameras: after the camera poses of a side changed
//    (semantic BA, injected drift), the side's fitted objects follow the
//    frames that observe them. For frame c the world correction is
//    D_c = new_world_from_cam_c * old_cam_from_world_c (it carries the frame's
//    observations to where the new pose puts them); an object takes the mean
//    of D_c over its observing frames (quaternions sign-aligned and
//    averaged, translations averaged), a per-frame trunk fit takes its own
//    frame's D_c. Frames unknown to either model are skipped; an object with
//    no known frame is left unchanged. This is exact when all observing
//    frames moved rigidly together and a first-order approximation of a
//    refit otherwise.

#include <string>
#include <unordered_map>
#include <vector>

#include "colmap_ext/geometry.h"
#include "colmap_ext/reconstruction.h"
#include "semantic/semantic_objects.h"

namespace treemorph {

Cylinder TransformCylinder(const Rigid3d& new_from_old, const Cylinder& c);
Plane TransformPlane(const Rigid3d& new_from_old, const Plane& p);

void TransformReconstruction(const Rigid3d& new_from_old, Reconstruction* rec);
void TransformSideSemantics(const Rigid3d& new_from_old, SideSemantics* s);

// Mean of rigid transforms (quaternion average, translation average).
Rigid3d AverageRigid(const std::vector<Rigid3d>& transforms);

void MoveSemanticsWithCameras(const Reconstruction& old_rec,
                              const Reconstruction& new_rec, SideSemantics* s);

}  // namespace treemorph
