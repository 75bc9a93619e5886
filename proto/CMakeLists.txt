find_package(OpenSSL REQUIRED COMPONENTS Crypto)
add_library(dem_proto job_spec.cpp packing_text.cpp codec.cpp rfc3339.cpp series_text.cpp
  version.cpp worker_protocol.cpp)
add_library(dem::proto ALIAS dem_proto)
target_include_directories(dem_proto PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(dem_proto PUBLIC nlohmann_json::nlohmann_json PRIVATE OpenSSL::Crypto)
target_compile_definitions(dem_proto PRIVATE DEM_VERSION="${PROJECT_VERSION}")
