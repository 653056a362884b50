// The camera's geometry as the hub sees it (the CameraInfo record): its pose as angles, its
// field of view, and the ground it covers, from the georeferencing table.
//
// The coverage is where the table's rays meet the surface close enough for the detector:
// the image is sampled every `stride_px` pixels; each quad of four neighbouring samples whose
// rays meet the surface within one continuous patch (ranges within 10 % of each other, so a
// quad straddling a building's edge and the street behind it is not bridged) and where a
// standing person would be at least `min_person_px` tall is filled on a grid in the site
// frame. The outer boundary of the largest filled region, simplified to at most `max_points`,
// is the ring. What a building hides from the camera is not filled (its rays stop on the
// building), so it shows as a notch in the ring where it reaches the coverage's far edge. A
// hidden pocket wholly surrounded by seen ground (behind a kiosk, say) is inside the outer
// ring; the record carries one ring.
#pragma once

#include <cstdint>
#include <vector>

#include "common/config/livemap_config.hpp"
#include "common/core/time.hpp"
#include "common/records/records.hpp"
#include "edge/app/georeferencing.hpp"

namespace livemap::edge {

struct CoverageOptions {
  int stride_px = 4;
  double min_person_px = 24;
  double person_height_m = 1.7;
  std::size_t max_points = 64;   // the wire's bound
  int max_grid_cells = 1024;     // per side of the rasterising grid
};

struct GroundCoverage {
  std::vector<Vec2> ring;        // counter-clockwise, site frame; empty: none found
  double area_m2 = 0;            // of the ring
  double filled_area_m2 = 0;     // of the filled cells (all regions, before simplifying)
  // The sampled quads: all with four surface points, those across a depth edge, those where
  // a person would be too small.
  std::size_t quads = 0, quads_depth_edge = 0, quads_too_small = 0;
};

GroundCoverage ground_coverage(const Georeferencing& g, const CoverageOptions& options = {});

// The camera's pose as yaw (bearing of the optical axis), pitch and roll.
CameraPose pose_angles(const geo::CameraModel& camera);

// The CameraInfo the edge sends: pose, field of view, frame rate and coverage. The geometry
// hash changes with anything but the time and the frame rate.
CameraInfo make_camera_info(const std::string& camera_id, const Georeferencing* g, const GroundCoverage& coverage, int width_px,
                            int height_px, double fps, UtcTime now);

}  // namespace livemap::edge
