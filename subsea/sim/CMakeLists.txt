# The sonar simulator: sonar models, seabeds and objects, trajectories, navigation errors,
# image formation, ground truth. Used by fls-subsea (default source), fls-sim and the benches.
fls_library(fls_sim
  SOURCES src/nav_errors.cc src/seabed.cc src/simulator.cc src/sonar_model.cc src/sonar_renderer.cc
          src/trajectory.cc
  PUBLIC_DEPS fls_common fls_proto
  PRIVATE_DEPS opencv_imgproc)
