# The wire schema and the daemon configs; generated code is one library, nothing else lives here.
add_library(fls_proto STATIC fls/proto/wire.proto fls/proto/config.proto fls/proto/recording.proto)
protobuf_generate(TARGET fls_proto LANGUAGE cpp
                  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR}
                  PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR})
target_include_directories(fls_proto PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(fls_proto PUBLIC protobuf::libprotobuf)
target_compile_features(fls_proto PUBLIC cxx_std_20)
