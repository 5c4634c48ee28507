#pragma once
// The paper's scanner (section 4.1) as a ready-made model, for synthetic data, the simulator's renderer
// and tests: fx 3293.8, fy 3291.5, x0 615.11, y0 522.84 px on a 1280x1024 sensor, stand-off ~132 mm,
// laser plane [0.9398, 0.0044, 0.3416, 4.1925].
//
// The paper's printed R_w has det −1 (its block frame is left-handed). Ours is the same camera with the
// block's Y axis reversed (R_w's second column negated, then projected to the nearest rotation), which
// makes the scanner frame right-handed; the laser plane is used as printed, in our frame, and the scanner
// origin sits on the optical axis at the paper's stand-off (see reference_camera_from_scanner).
// The paper's distortion values are not usable as printed (k1 = 3e-7 px⁻² would move a corner pixel by
// ~150 px); reference_dlt_distortion() is a realistic one of similar character (barrel ~5 px at the
// corners, tangential ~0.5 px).

#include "optics/camera_model.h"
#include "optics/dlt_camera_model.h"
#include "optics/laser_plane.h"
#include "optics/opencv_camera_model.h"

namespace scancell::optics {

PinholeIntrinsics reference_intrinsics();
ImageSize reference_image_size();
Eigen::Isometry3d reference_camera_from_scanner();
LaserPlane reference_laser_plane();
DltDistortion reference_dlt_distortion();
OpenCvDistortion reference_opencv_distortion();  // comparable magnitude, in OpenCV's normalised terms

DltCameraModel reference_dlt_camera();
OpenCvCameraModel reference_opencv_camera();

}  // namespace scancell::optics
