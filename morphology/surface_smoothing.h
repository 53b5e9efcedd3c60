// Surface-noise smoothing of a canopy's points before its volume and height.
//
// Not in the paper. A convex hull (and an alpha shape's outer boundary)
// is made of the cloud's most extreme points, so depth noise inflates it:
// a surface noise of sigma moves the hull out by about 2-2.5 sigma, and on
// a crown of 0.35 m^3 (equivalent radius 0.44 m) every centimetre out is
// +7 % of volume. The fused clouds of the synthetic rows have sigma 7-8 mm
// (measured on the trunks against their fitted cylinders), and their
// canopy hulls came out 10-19 % too large even where the segmentation was
// right. Each point is replaced by the mean of the points within `radius_m`
// of it (itself included): the noise across the surface drops by about the
// square root of the neighbour count, while the crown's shape at scales
// above the radius stays (a sphere of radius R shrinks by about
// radius^2 / (4 R): 0.5 mm at R = 0.44 m, radius 3 cm).
// A radius of 3 cm is 1.5 times the fused cloud's 2 cm voxel: a point's
// 3x3x3 voxel neighbourhood, a few to a dozen points on a surface.
//
// measure_trees no longer smooths by default (session 8). Run on the
// ground-truth camera poses (no SfM, no semantic BA; same depth
// refinement, cloud and segmentation), the canopy's foliage points are
// within 1 % of the true hull as fused, and 3 cm of smoothing takes them
// 5-8 % below it: a crown's hull is made of single protruding leaves, and
// the neighbourhood mean pulls those in. What inflated the hulls were bare
// wood below and beside the leaves and leaf-coloured specks on it (now left
// out, MeasureOptions::canopy_foliage_only) and, with estimated poses, the
// two sides' residual misregistration, which smoothing hid rather than
// removed.
#pragma once

#include <Eigen/Core>
#include <vector>

namespace treemorph {

// The neighbourhood mean of every point (exact fixed-radius search on a
// grid of cells of edge radius_m). radius_m <= 0 returns the points as they
// are. Non-finite points are returned as they are and are nobody's
// neighbour.
std::vector<Eigen::Vector3d> SmoothSurfaceNoise(
    const std::vector<Eigen::Vector3d>& points, double radius_m);

}  // namespace treemorph
