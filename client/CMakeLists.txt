# dem-client: the command-line client. Depends on proto only (its codecs: base64, SHA-256) and
# Boost.Asio; never on the engine or the daemon.
find_package(Boost 1.74 REQUIRED)

# All but main(): the command table and its handlers, the command line, the connection; tested
# on their own (tests/unit/test_client_commands.cpp, SweepArgs in tests/service).
add_library(dem_client_lib STATIC commands.cpp exit_codes.cpp format.cpp options.cpp
  rpc_client.cpp sweep_args.cpp)
add_library(dem::client_lib ALIAS dem_client_lib)
target_link_libraries(dem_client_lib PUBLIC dem::proto nlohmann_json::nlohmann_json
  Boost::headers Threads::Threads)
target_include_directories(dem_client_lib PUBLIC ${PROJECT_SOURCE_DIR})
target_compile_definitions(dem_client_lib PUBLIC BOOST_ASIO_NO_DEPRECATED)

add_executable(dem-client main.cpp)
target_link_libraries(dem-client PRIVATE dem::client_lib)
