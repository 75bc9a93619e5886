# dem-client: the command-line client. Depends on proto only (and Boost.Asio, OpenSSL for
# SHA-256); never on the engine or the daemon.
find_package(Boost 1.74 REQUIRED)
find_package(OpenSSL REQUIRED COMPONENTS Crypto)

add_executable(dem-client main.cpp rpc_client.cpp client_util.cpp)
target_link_libraries(dem-client PRIVATE dem::proto Boost::headers OpenSSL::Crypto
  Threads::Threads)
target_compile_definitions(dem-client PRIVATE DEM_VERSION="${PROJECT_VERSION}"
  BOOST_ASIO_NO_DEPRECATED)
