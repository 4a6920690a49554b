# The pure code over bytes: the decoders and encoders of every format (frames, envelopes, modem
# packets and the ARQ over them, recordings, Oculus logs, image codecs). No sockets or threads;
# what the fuzz targets (tests/fuzz) call, in a library of its own so that the fuzz build
# compiles only this.
fls_library(fls_codecs
  SOURCES
    src/crc32c.cc
    src/envelope.cc
    src/framing.cc
    src/image_codec.cc
    src/limits.cc
    src/link/arq.cc src/link/fragmenter.cc src/link/packet.cc src/link/seal.cc
    src/oculus_reader.cc
    src/recording.cc
    src/status.cc
  PUBLIC_DEPS
    fls_proto Eigen3::Eigen opencv_core nlohmann_json::nlohmann_json
  PRIVATE_DEPS
    opencv_imgproc opencv_imgcodecs zstd::libzstd_shared PkgConfig::sodium)

# Everything else both sides share: the frame model, geodesy, the link client and its
# transport, the tile mosaic, configs, the clock, logging and the command line.
fls_library(fls_common
  SOURCES
    src/append_log.cc
    src/cli.cc
    src/clock.cc
    src/config_util.cc
    src/files.cc
    src/frame_source.cc
    src/framed_connection.cc
    src/geo.cc
    src/gis_export.cc
    src/link_client.cc
    src/link/key_store.cc src/link/priority_queue.cc src/link/queue_journal.cc
    src/link/transport.cc
    src/log.cc
    src/mosaic_export.cc
    src/partial_codec.cc
    src/tile_mosaic.cc
  PUBLIC_DEPS
    fls_codecs fls_proto Eigen3::Eigen opencv_core opencv_imgproc Boost::headers
    Boost::program_options spdlog::spdlog nlohmann_json::nlohmann_json Threads::Threads
  PRIVATE_DEPS
    opencv_imgcodecs zstd::libzstd_shared geotiff::geotiff)
target_compile_definitions(fls_common PRIVATE FLS_VERSION_STRING="${PROJECT_VERSION}")
