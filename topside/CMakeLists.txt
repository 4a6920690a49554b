# fls-topside: the vessel's station (global mosaic, exports, commands, the operator console).

# The console's page and Leaflet (from npm, installed by scripts/install-deps) are compiled into
# the binary, so the console works at sea with no internet.
set(console_web ${CMAKE_CURRENT_SOURCE_DIR}/console/web)
set(leaflet_dist ${CMAKE_CURRENT_SOURCE_DIR}/console/node_modules/leaflet/dist)
if(NOT EXISTS ${leaflet_dist}/leaflet.js)
  message(FATAL_ERROR "Leaflet is missing (${leaflet_dist}/leaflet.js): run scripts/install-deps, "
                      "which runs 'npm ci' in topside/console")
endif()
set(console_entries
    "/index.html|html|${console_web}/index.html"
    "/console.js|js|${console_web}/console.js"
    "/console.css|css|${console_web}/console.css"
    "/leaflet/leaflet.js|js|${leaflet_dist}/leaflet.js"
    "/leaflet/leaflet.css|css|${leaflet_dist}/leaflet.css")
set(console_files)
foreach(entry IN LISTS console_entries)
  string(REPLACE "|" ";" parts "${entry}")
  list(GET parts 2 path)
  list(APPEND console_files ${path})
endforeach()
set(console_assets_cc ${CMAKE_CURRENT_BINARY_DIR}/console_assets.cc)
# One entry per line (a list on the command line would need its semicolons escaped).
string(REPLACE ";" "\n" console_entries_lines "${console_entries}")
file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/console_assets.list "${console_entries_lines}\n")
add_custom_command(
  OUTPUT ${console_assets_cc}
  COMMAND ${CMAKE_COMMAND} -DOUT=${console_assets_cc}
          -DLIST=${CMAKE_CURRENT_BINARY_DIR}/console_assets.list
          -P ${PROJECT_SOURCE_DIR}/cmake/EmbedFiles.cmake
  DEPENDS ${console_files} ${PROJECT_SOURCE_DIR}/cmake/EmbedFiles.cmake
          ${CMAKE_CURRENT_BINARY_DIR}/console_assets.list
  COMMENT "Embedding the operator console's files"
  VERBATIM)

# Who may use the console (the secret, Host, Origin), from a request's bytes: apart, so that
# the console_request fuzz target builds with the quick ones.
fls_library(fls_console_access
  SOURCES src/console_access.cc
  PUBLIC_DEPS fls_codecs Boost::headers nlohmann_json::nlohmann_json
  PRIVATE_DEPS PkgConfig::sodium)

fls_library(fls_topside
  SOURCES src/command_tracker.cc src/console.cc src/console_server.cc src/global_mosaic.cc
          src/fleet.cc src/station.cc src/topside_app.cc ${console_assets_cc}
  PUBLIC_DEPS fls_common fls_proto fls_console_access
  PRIVATE_DEPS opencv_imgproc opencv_imgcodecs)
fls_executable(fls-topside SOURCES app/main.cc DEPS fls_topside)
