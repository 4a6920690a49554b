# fls-topside: the vessel's station (global mosaic, exports, commands).
fls_library(fls_topside
  SOURCES src/command_tracker.cc src/global_mosaic.cc src/station.cc src/topside_app.cc
  PUBLIC_DEPS fls_common fls_proto
  PRIVATE_DEPS opencv_imgproc)
fls_executable(fls-topside SOURCES app/main.cc DEPS fls_topside)
