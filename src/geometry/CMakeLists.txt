scancell_add_library(NAME geometry
  SOURCES rigid_transform.cc abb_pose.cc pose_interpolation.cc dh_chain.cc irb4400_kinematics.cc
  LIBS Eigen3::Eigen)
