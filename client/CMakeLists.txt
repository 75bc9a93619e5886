# dem-client: the command-line client. Depends on proto only (its codecs: base64, SHA-256) and
# Boost.Asio; never on the engine or the daemon.
find_package(Boost 1.74 REQUIRED)

add_executable(dem-client main.cpp rpc_client.cpp)
target_link_libraries(dem-client PRIVATE dem::proto Boost::headers Threads::Threads)
target_compile_definitions(dem-client PRIVATE DEM_VERSION="${PROJECT_VERSION}"
  BOOST_ASIO_NO_DEPRECATED)
