# fls-sim: simulated missions to recordings, ground truth and previews.
fls_library(fls_simtool
  SOURCES src/preview.cc src/sim_tool.cc
  PUBLIC_DEPS fls_sim fls_common
  PRIVATE_DEPS opencv_imgproc opencv_imgcodecs)
fls_executable(fls-sim SOURCES app/main.cc DEPS fls_simtool)
