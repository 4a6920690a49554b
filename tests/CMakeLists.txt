# GoogleTest suites, one binary per library area, registered with ctest.
include(GoogleTest)

# Small shared test support: matchers, paths of the built executables.
add_library(fls_test_support STATIC support/src/test_support.cc)
target_include_directories(fls_test_support PUBLIC support/include)
target_link_libraries(fls_test_support PUBLIC fls_common GTest::gtest)
fls_warnings(fls_test_support)
# Where this build's executables and sources are; FLS_BIN_DIR / FLS_SOURCE_DIR override them.
target_compile_definitions(fls_test_support PRIVATE
  FLS_DEFAULT_BIN_DIR="${CMAKE_BINARY_DIR}/bin" FLS_DEFAULT_SOURCE_DIR="${CMAKE_SOURCE_DIR}")

# THREADED (the "threaded" label, run under ThreadSanitizer by scripts/sanitize): the tests whose
# code runs on more than one thread: the console server on a thread of its own (topside_test);
# LinkClient, whose Asio resolver runs getaddrinfo on a thread of Asio's, in the test process
# (link_client_test) and in the daemons a test starts (topside_restart_test); OpenCV's resize,
# warpAffine, dft and codecs, which run on its TBB thread pool, over the tile mosaic, its spill
# to disk and the partial codec (common_test). Nothing else of ours starts a thread.
fls_test(common_test THREADED
  SOURCES
    common/config_util_test.cc
    common/envelope_test.cc
    common/framing_test.cc
    common/image_codec_test.cc
    common/partial_codec_test.cc
    common/tile_mosaic_test.cc
    common/tile_mosaic_state_test.cc
    common/tile_spill_test.cc
  DEPS fls_common)
fls_test(geo_test SOURCES common/geo_test.cc DEPS fls_common)
fls_test(link_queue_test SOURCES common/link_queue_test.cc DEPS fls_common)
fls_test(seal_test SOURCES common/seal_test.cc DEPS fls_common PkgConfig::sodium)
fls_test(oculus_reader_test SOURCES common/oculus_reader_test.cc DEPS fls_common)
fls_test(recording_test SOURCES common/recording_test.cc DEPS fls_common)
fls_test(link_sim_test SOURCES link_sim/channel_test.cc link_sim/relay_test.cc DEPS fls_link_sim)
fls_test(link_model_test SOURCES link_sim/medium_test.cc DEPS fls_link_sim)
fls_test(modem_relay_test SOURCES link_sim/modem_relay_test.cc DEPS fls_link_sim)
fls_test(transport_test SOURCES common/transport_test.cc DEPS fls_common fls_link_sim)
fls_test(link_transport_test SOURCES common/link_transport_test.cc DEPS fls_common fls_link_sim)
fls_test(gis_export_test SOURCES common/gis_export_test.cc DEPS fls_common TIFF::TIFF)
fls_test(append_log_test SOURCES common/append_log_test.cc DEPS fls_common)
fls_test(subsea_test
  SOURCES subsea/nav_filter_test.cc subsea/projector_test.cc subsea/registration_test.cc
          subsea/partial_policy_test.cc subsea/static_sonar_test.cc subsea/vehicle_test.cc
          subsea/vehicle_registration_test.cc subsea/resumable_vehicle_test.cc
          subsea/limits_test.cc
  DEPS fls_subsea)
fls_test(snapshot_test SOURCES subsea/mission_snapshot_test.cc subsea/vehicle_state_test.cc
  DEPS fls_subsea)
fls_test(atr_test SOURCES subsea/atr_test.cc DEPS fls_subsea)
fls_test(mission_executor_test SOURCES subsea/mission_executor_test.cc DEPS fls_subsea)
fls_test(topside_test THREADED
  SOURCES topside/command_tracker_test.cc topside/console_test.cc topside/console_access_test.cc
          topside/global_mosaic_test.cc topside/fleet_test.cc topside/station_test.cc
          topside/operating_area_test.cc
  DEPS fls_topside)
fls_test(frame_source_test SOURCES common/frame_source_test.cc DEPS fls_common)
fls_test(sim_test
  SOURCES sim/nav_errors_test.cc sim/trajectory_test.cc sim/simulator_test.cc
          sim/sim_state_test.cc
  DEPS fls_sim)
fls_test(integration_test
  SOURCES integration/cli_test.cc integration/demo_test.cc integration/inspect_test.cc
          integration/offline_test.cc integration/sim_cli_test.cc integration/bench_link_test.cc
          integration/bench_soak_test.cc integration/bench_load_test.cc
          integration/hostile_input_test.cc
  DEPS fls_common)
add_dependencies(integration_test fls-demo fls-link-sim fls-subsea fls-topside fls-inspect fls-sim
                 fls-bench fls-linkbudget)
fls_test(link_client_test THREADED SOURCES integration/link_client_test.cc DEPS fls_common fls_demo)
add_dependencies(link_client_test fls-link-sim)
fls_test(topside_restart_test THREADED SOURCES integration/topside_restart_test.cc
         DEPS fls_common fls_demo)
add_dependencies(topside_restart_test fls-link-sim fls-topside fls-subsea)
fls_test(link_security_test SOURCES integration/link_security_test.cc DEPS fls_common fls_demo)
add_dependencies(link_security_test fls-link-sim fls-topside fls-subsea fls-key)
fls_test(subsea_restart_test SOURCES integration/subsea_restart_test.cc DEPS fls_common fls_demo)
add_dependencies(subsea_restart_test fls-link-sim fls-topside fls-subsea)
fls_test(bad_conditions_test SOURCES integration/bad_conditions_test.cc DEPS fls_common fls_demo)
add_dependencies(bad_conditions_test fls-link-sim fls-topside fls-subsea)
fls_test(link_integrity_test SOURCES integration/link_integrity_test.cc DEPS fls_common fls_demo)
add_dependencies(link_integrity_test fls-link-sim fls-topside fls-subsea fls-key)
fls_test(console_process_test SOURCES integration/console_process_test.cc DEPS fls_common fls_demo)
add_dependencies(console_process_test fls-topside)
# The longest tests first under ctest -j (cmake/TestCosts.cmake says why).
set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES
             ${PROJECT_SOURCE_DIR}/cmake/TestCosts.cmake)

# The fuzz targets' corpus replays (and, with FLS_FUZZ, the libFuzzer binaries).
add_subdirectory(fuzz)

# The operator console in Debian's headless Chromium, driven by playwright-core (npm, installed
# by scripts/install-deps; no browser is downloaded): a whole mission with fls-demo --serve.
find_program(FLS_NODE node)
set(FLS_CHROMIUM /usr/bin/chromium CACHE FILEPATH "Chromium for the browser tests")
if(FLS_NODE)
  add_test(NAME Browser.ConsoleShowsTheMosaicAndAClickedGoBackIsAckedAndExecuted
           COMMAND ${FLS_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/browser/console_test.cjs
                   --bin ${CMAKE_BINARY_DIR}/bin
                   --modules ${PROJECT_SOURCE_DIR}/topside/console/node_modules
                   --chromium ${FLS_CHROMIUM}
                   --out ${CMAKE_BINARY_DIR}/browser)
  set_tests_properties(Browser.ConsoleShowsTheMosaicAndAClickedGoBackIsAckedAndExecuted
                       PROPERTIES TIMEOUT 600 PROCESSORS 2 COST 1000)
  # A fleet station (two vehicles, each its own fls-subsea, fls-link-sim and key): the
  # selector, each vehicle's own mosaic and commands, then 20 pages at once.
  add_test(NAME Browser.AFleetConsoleShowsEachVehicleApartAndServesTwentyPages
           COMMAND ${FLS_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/browser/fleet_test.cjs
                   --bin ${CMAKE_BINARY_DIR}/bin
                   --modules ${PROJECT_SOURCE_DIR}/topside/console/node_modules
                   --chromium ${FLS_CHROMIUM}
                   --out ${CMAKE_BINARY_DIR}/browser-fleet)
  set_tests_properties(Browser.AFleetConsoleShowsEachVehicleApartAndServesTwentyPages
                       PROPERTIES TIMEOUT 600 PROCESSORS 2 COST 900)
else()
  message(WARNING "node not found: the browser tests are not registered (run scripts/install-deps)")
endif()
