# dem-client: the command-line client. Depends on proto only (its codecs: base64, SHA-256) and
# Boost.Asio; never on the engine or the daemon.
find_package(Boost 1.74 REQUIRED)

# The pure pieces of the command line, tested on their own (tests/unit/test_sweep_args.cpp).
add_library(dem_client_lib STATIC sweep_args.cpp)
add_library(dem::client_lib ALIAS dem_client_lib)
target_link_libraries(dem_client_lib PUBLIC nlohmann_json::nlohmann_json)
target_include_directories(dem_client_lib PUBLIC ${PROJECT_SOURCE_DIR})

add_executable(dem-client main.cpp exit_codes.cpp format.cpp options.cpp rpc_client.cpp)
target_link_libraries(dem-client PRIVATE dem::client_lib dem::proto Boost::headers
  Threads::Threads)
target_compile_definitions(dem-client PRIVATE DEM_VERSION="${PROJECT_VERSION}"
  BOOST_ASIO_NO_DEPRECATED)
