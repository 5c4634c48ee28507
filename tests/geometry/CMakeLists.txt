scancell_add_test(NAME geometry_tests
  SOURCES rigid_transform_test.cc abb_pose_test.cc pose_interpolation_test.cc dh_chain_test.cc irb4400_kinematics_test.cc
  LIBS scancell::geometry)
