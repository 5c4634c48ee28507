#include "optics/reference_scanner.h"

#include "geometry/rigid_transform.h"

namespace scancell::optics {

PinholeIntrinsics reference_intrinsics() {
  PinholeIntrinsics intrinsics;
  intrinsics.fx_px = 3293.8;
  intrinsics.fy_px = 3291.5;
  intrinsics.cx_px = 615.11;
  intrinsics.cy_px = 522.84;
  return intrinsics;
}

ImageSize reference_image_size() { return {1280, 1024}; }

Eigen::Isometry3d reference_camera_from_scanner() {
  Eigen::Matrix3d rotation;              // the paper's R_w ...
  rotation << -0.9998, 0.0124, -0.0128,  //
      -0.0112, -0.9996, -0.0265,         //
      0.0132, 0.02630, -0.9996;
  rotation.col(1) = -rotation.col(1);  // ... with the block's Y reversed: det +1
  // The paper's T_w = (10.36, 9.20, 131.96) puts its laser plane outside the image (it crosses Z = 0 at
  // X = -4.46 mm, ~1370 px from the principal point); we keep the stand-off and put the scanner origin
  // on the optical axis instead, so the stripe sweeps u ~ 620..860 px over a ±12 mm depth of field.
  return geometry::make_isometry(geometry::nearest_rotation(rotation), Eigen::Vector3d(0.0, 0.0, 131.957));
}

LaserPlane reference_laser_plane() { return LaserPlane::from_coefficients(0.9398, 0.0044, 0.3416, 4.1925); }

DltDistortion reference_dlt_distortion() {
  DltDistortion distortion;
  distortion.k1 = -1.0e-8;
  distortion.k2 = 5.0e-15;
  distortion.k3 = 0.0;
  distortion.p1 = -2.0e-7;
  distortion.p2 = 1.5e-7;
  return distortion;
}

OpenCvDistortion reference_opencv_distortion() {
  OpenCvDistortion distortion;
  distortion.k1 = -0.11;
  distortion.k2 = 0.6;
  distortion.p1 = 5.0e-4;
  distortion.p2 = -6.5e-4;
  distortion.k3 = 0.0;
  return distortion;
}

DltCameraModel reference_dlt_camera() {
  return DltCameraModel(reference_intrinsics(), reference_dlt_distortion(), reference_camera_from_scanner(),
                        reference_image_size());
}

OpenCvCameraModel reference_opencv_camera() {
  return OpenCvCameraModel(reference_intrinsics(), reference_opencv_distortion(), reference_camera_from_scanner(),
                           reference_image_size());
}

}  // namespace scancell::optics
