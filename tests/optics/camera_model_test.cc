#include <gtest/gtest.h>

#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <random>
#include <vector>

#include "geometry/rigid_transform.h"
#include "optics/dlt_camera_model.h"
#include "optics/laser_plane.h"
#include "optics/opencv_camera_model.h"
#include "optics/reference_scanner.h"

namespace scancell::optics {
namespace {

// Scanner-frame points spread over the reference scanner's field and ±12 mm depth of field.
std::vector<Eigen::Vector3d> field_points(std::mt19937& random, int count) {
  std::uniform_real_distribution<double> x(-20.0, 20.0), y(-16.0, 16.0), z(-12.0, 12.0);
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < count; ++i) points.emplace_back(x(random), y(random), z(random));
  return points;
}

cv::Mat camera_matrix_cv(const PinholeIntrinsics& k) {
  return (cv::Mat_<double>(3, 3) << k.fx_px, 0, k.cx_px, 0, k.fy_px, k.cy_px, 0, 0, 1);
}

cv::Mat distortion_cv(const OpenCvDistortion& d) { return (cv::Mat_<double>(1, 5) << d.k1, d.k2, d.p1, d.p2, d.k3); }

TEST(OpenCvCameraModel, ProjectionAgreesWithCvProjectPoints) {
  std::mt19937 random(11);
  const OpenCvCameraModel camera = reference_opencv_camera();
  const auto points = field_points(random, 200);
  std::vector<cv::Point3d> object;
  for (const auto& p : points) object.emplace_back(p.x(), p.y(), p.z());
  cv::Mat rotation_cv(3, 3, CV_64F), rvec, tvec(3, 1, CV_64F);
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) rotation_cv.at<double>(r, c) = camera.camera_from_scanner().linear()(r, c);
    tvec.at<double>(r) = camera.camera_from_scanner().translation()(r);
  }
  cv::Rodrigues(rotation_cv, rvec);
  std::vector<cv::Point2d> expected;
  cv::projectPoints(object, rvec, tvec, camera_matrix_cv(camera.intrinsics()), distortion_cv(camera.distortion()),
                    expected);
  for (size_t i = 0; i < points.size(); ++i) {
    const auto pixel = camera.project(points[i]);
    ASSERT_TRUE(pixel.has_value());
    EXPECT_NEAR(pixel->x(), expected[i].x, 1e-6);
    EXPECT_NEAR(pixel->y(), expected[i].y, 1e-6);
  }
}

TEST(OpenCvCameraModel, UndistortionAgreesWithCvUndistortPoints) {
  std::mt19937 random(12);
  const OpenCvCameraModel camera = reference_opencv_camera();
  std::uniform_real_distribution<double> u(0.0, 1279.0), v(0.0, 1023.0);
  std::vector<cv::Point2d> distorted;
  for (int i = 0; i < 200; ++i) distorted.emplace_back(u(random), v(random));
  const cv::Mat k = camera_matrix_cv(camera.intrinsics());
  std::vector<cv::Point2d> undistorted;
  // Enough iterations for OpenCV's fixed point to converge, so both are exact.
  cv::undistortPoints(distorted, undistorted, k, distortion_cv(camera.distortion()), cv::noArray(), k,
                      cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 200, 1e-14));
  for (size_t i = 0; i < distorted.size(); ++i) {
    const Eigen::Vector2d ideal = camera.undistort_pixel({distorted[i].x, distorted[i].y});
    EXPECT_NEAR(ideal.x(), undistorted[i].x, 1e-6);
    EXPECT_NEAR(ideal.y(), undistorted[i].y, 1e-6);
    EXPECT_LT((camera.distort_pixel(ideal) - Eigen::Vector2d(distorted[i].x, distorted[i].y)).norm(), 1e-9);
  }
}

TEST(CameraModel, RayFromProjectedPixelPassesThroughThePoint) {
  std::mt19937 random(13);
  const DltCameraModel dlt = reference_dlt_camera();
  const OpenCvCameraModel opencv = reference_opencv_camera();
  for (const CameraModel* camera : {static_cast<const CameraModel*>(&dlt), static_cast<const CameraModel*>(&opencv)}) {
    for (const auto& point : field_points(random, 300)) {
      const auto pixel = camera->project(point);
      ASSERT_TRUE(pixel.has_value());
      const Ray3 ray = camera->ray_from_pixel(*pixel);
      EXPECT_NEAR(ray.direction.norm(), 1.0, 1e-12);
      const Eigen::Vector3d to_point = point - ray.origin_mm;
      const double along_mm = to_point.dot(ray.direction);
      EXPECT_GT(along_mm, 0.0);
      EXPECT_LT((to_point - along_mm * ray.direction).norm(), 1e-9) << camera->kind();
    }
  }
}

TEST(CameraModel, PointBehindTheCameraDoesNotProject) {
  const DltCameraModel camera = reference_dlt_camera();
  EXPECT_FALSE(camera.project(camera.camera_centre_scanner_mm() - 10.0 * camera.ray_from_pixel({615, 522}).direction)
                   .has_value());
}

TEST(CameraModel, LeftHandedCameraFromScannerIsRefused) {
  Eigen::Isometry3d reflected = reference_camera_from_scanner();
  reflected.linear().col(1) *= -1.0;  // the paper's printed R_w: det -1
  EXPECT_THROW(DltCameraModel(reference_intrinsics(), {}, reflected, reference_image_size()), std::invalid_argument);
}

TEST(DltCameraModel, DltMatrixDecomposesBackToTheModel) {
  const DltCameraModel camera = reference_dlt_camera();
  const DltMatrix dlt = camera.dlt_matrix();
  EXPECT_DOUBLE_EQ(dlt(2, 3), 1.0);  // L12 = 1
  const DltCameraModel decomposed =
      DltCameraModel::from_dlt_matrix(3.7 * dlt, camera.distortion(), camera.image_size());
  EXPECT_NEAR(decomposed.intrinsics().fx_px, 3293.8, 1e-8);
  EXPECT_NEAR(decomposed.intrinsics().fy_px, 3291.5, 1e-8);
  EXPECT_NEAR(decomposed.intrinsics().cx_px, 615.11, 1e-8);
  EXPECT_NEAR(decomposed.intrinsics().cy_px, 522.84, 1e-8);
  EXPECT_NEAR(decomposed.intrinsics().skew, 0.0, 1e-8);
  const auto diff = geometry::difference(decomposed.camera_from_scanner(), camera.camera_from_scanner());
  EXPECT_LT(diff.translation_mm, 1e-9);
  EXPECT_LT(diff.rotation_rad, 1e-12);
}

TEST(DltCameraModel, LeftHandedDltMatrixIsRefusedWithAMessage) {
  const DltCameraModel camera = reference_dlt_camera();
  DltMatrix dlt = camera.dlt_matrix();
  dlt.col(1) *= -1.0;  // the same camera seen through a block frame with Y reversed
  try {
    DltCameraModel::from_dlt_matrix(dlt, {}, camera.image_size());
    FAIL() << "a left-handed DLT was accepted";
  } catch (const std::invalid_argument& error) {
    EXPECT_NE(std::string(error.what()).find("left-handed"), std::string::npos);
  }
}

TEST(DltCameraModel, DistortionFollowsThePapersEquation8) {
  DltDistortion distortion;
  distortion.k1 = 1e-8;
  distortion.p1 = 2e-7;
  const DltCameraModel camera(reference_intrinsics(), distortion, reference_camera_from_scanner(),
                              reference_image_size());
  // X' = 100, Y' = 50: r = 12500; δx = k1 X' r + p1 (2X'² + r), δy = k1 Y' r + p1 (2 X' Y').
  const Eigen::Vector2d ideal(615.11 + 100.0, 522.84 + 50.0);
  const Eigen::Vector2d observed = camera.distort_pixel(ideal);
  EXPECT_NEAR(observed.x() - ideal.x(), 1e-8 * 100 * 12500 + 2e-7 * (2 * 1e4 + 12500), 1e-12);
  EXPECT_NEAR(observed.y() - ideal.y(), 1e-8 * 50 * 12500 + 2e-7 * (2 * 100 * 50), 1e-12);
}

TEST(Triangulation, StripePixelsTriangulateOntoTheLaserPlane) {
  std::mt19937 random(14);
  const DltCameraModel camera = reference_dlt_camera();
  const LaserPlane plane = reference_laser_plane();
  std::uniform_real_distribution<double> y(-16.0, 16.0), z(-12.0, 12.0);
  int in_image = 0;
  for (int i = 0; i < 300; ++i) {
    // A point on the plane: solve a X + b Y + c Z + d = 0 for X.
    const double yy = y(random), zz = z(random);
    const Eigen::Vector3d point(-(plane.normal.y() * yy + plane.normal.z() * zz + plane.offset_mm) / plane.normal.x(),
                                yy, zz);
    const auto pixel = camera.project(point);
    ASSERT_TRUE(pixel.has_value());
    if (pixel->x() >= 0 && pixel->x() < 1280 && pixel->y() >= 0 && pixel->y() < 1024) ++in_image;
    const auto triangulated = triangulate(camera, plane, *pixel);
    ASSERT_TRUE(triangulated.has_value());
    EXPECT_LT((*triangulated - point).norm(), 1e-9);
  }
  EXPECT_GT(in_image, 250);  // the reference geometry puts the stripe in the image
}

TEST(Triangulation, ParallelRayHasNoIntersection) {
  Ray3 ray;
  ray.direction = Eigen::Vector3d::UnitY();
  EXPECT_FALSE(intersect(ray, LaserPlane::from_coefficients(1, 0, 0, 5)).has_value());
  EXPECT_THROW(LaserPlane::from_coefficients(0, 0, 0, 1), std::invalid_argument);
}

}  // namespace
}  // namespace scancell::optics
