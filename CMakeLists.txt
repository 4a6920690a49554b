cmake_minimum_required(VERSION 3.22)
project(fls VERSION 0.1.0 DESCRIPTION "Forward-looking sonar mosaicing for mine countermeasures"
        LANGUAGES CXX)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(FLS_BUILD_TESTS "Build the GoogleTest suites" ON)
option(FLS_WERROR "Treat warnings in our own code as errors" ON)
# libFuzzer targets (tests/fuzz, docs/fuzzing.md): needs clang; every library of the build is then
# instrumented for the fuzzer and compiled with ASan and UBSan, so use a build folder of its own.
option(FLS_FUZZ "Build the libFuzzer targets with ASan and UBSan (clang only)" OFF)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)
find_package(Boost 1.74 REQUIRED COMPONENTS program_options)
find_package(Protobuf REQUIRED)
find_package(zstd REQUIRED)
find_package(Threads REQUIRED)
find_package(spdlog REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
# libsodium: ChaCha20-Poly1305 and BLAKE2b for the link's security (common/link/seal.h), a
# well-audited library instead of hand-written cryptography. Debian ships no CMake package.
find_package(PkgConfig REQUIRED)
pkg_check_modules(sodium REQUIRED IMPORTED_TARGET libsodium>=1.0.18)
# GeoTIFF exports (libgeotiff over libtiff; Debian ships no CMake config for libgeotiff).
find_package(TIFF REQUIRED)
find_path(GEOTIFF_INCLUDE_DIR geotiffio.h PATH_SUFFIXES geotiff REQUIRED)
find_library(GEOTIFF_LIBRARY NAMES geotiff REQUIRED)
add_library(geotiff::geotiff UNKNOWN IMPORTED)
set_target_properties(geotiff::geotiff PROPERTIES IMPORTED_LOCATION "${GEOTIFF_LIBRARY}"
                      INTERFACE_INCLUDE_DIRECTORIES "${GEOTIFF_INCLUDE_DIR}"
                      INTERFACE_LINK_LIBRARIES TIFF::TIFF)

if(FLS_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "FLS_FUZZ needs clang (libFuzzer): configure a build folder of its own "
                        "with -DCMAKE_CXX_COMPILER=clang++, as scripts/fuzz does")
  endif()
  # Every target, generated code included: coverage for the fuzzer, and sanitizers that stop at
  # the first error so that the fuzzer reports it as a crash.
  add_compile_options(-fsanitize=address,undefined,fuzzer-no-link -fno-sanitize-recover=all
                      -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(Sanitizers)  # FLS_SANITIZE (empty by default): scripts/sanitize, docs/testing.md
include(Linker)  # FLS_LINKER (empty by default: the compiler's linker)
include(FlsHelpers)

add_subdirectory(proto)
add_subdirectory(common)
add_subdirectory(link_sim)
add_subdirectory(subsea)
add_subdirectory(topside)
add_subdirectory(tools)

if(FLS_BUILD_TESTS)
  find_package(GTest REQUIRED)
  enable_testing()
  add_subdirectory(tests)  # With tests/fuzz.
elseif(FLS_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
