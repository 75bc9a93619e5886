# Service tests. Unit tests of the daemon's pure pieces (label unit), and the daemon end to end
# (label service): a real demd on 127.0.0.1 port 0, real dem-worker processes, the real
# dem-client.
find_package(Boost 1.74 REQUIRED)
find_package(OpenSSL REQUIRED COMPONENTS Crypto)

dem_test(test_daemon_units unit SOURCES test_daemon_units.cpp LIBS dem::daemon_lib dem::client_lib)

dem_test(test_service service SOURCES test_service.cpp
  LIBS dem::h5 Boost::headers OpenSSL::Crypto Threads::Threads)
target_compile_definitions(test_service PRIVATE
  DEMD_BIN="$<TARGET_FILE:demd>"
  DEM_CLIENT_BIN="$<TARGET_FILE:dem-client>"
  DEM_WORKER_BIN="$<TARGET_FILE:dem-worker>")
add_dependencies(test_service demd dem-client dem-worker)

# rpc-latency: the JSON-RPC load tool behind the latency numbers in docs/service.md (not a test).
add_executable(rpc-latency rpc_latency.cpp)
target_link_libraries(rpc-latency PRIVATE nlohmann_json::nlohmann_json Boost::headers
  Threads::Threads)

dem_test(test_hardening service SOURCES test_hardening.cpp
  LIBS Boost::headers Threads::Threads nlohmann_json::nlohmann_json)
target_compile_definitions(test_hardening PRIVATE
  DEMD_BIN="$<TARGET_FILE:demd>"
  DEM_CLIENT_BIN="$<TARGET_FILE:dem-client>"
  DEM_WORKER_BIN="$<TARGET_FILE:dem-worker>")
add_dependencies(test_hardening demd dem-client dem-worker)

dem_test(test_sweeps service SOURCES test_sweeps.cpp
  LIBS dem::h5 Boost::headers OpenSSL::Crypto Threads::Threads)
target_compile_definitions(test_sweeps PRIVATE
  DEMD_BIN="$<TARGET_FILE:demd>"
  DEM_CLIENT_BIN="$<TARGET_FILE:dem-client>"
  DEM_WORKER_BIN="$<TARGET_FILE:dem-worker>")
add_dependencies(test_sweeps demd dem-client dem-worker)

# The README's service commands, run as written (tests/service/readme_commands.sh).
add_test(NAME ReadmeServiceCommands
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/readme_commands.sh ${PROJECT_SOURCE_DIR}
    ${PROJECT_BINARY_DIR})
set_tests_properties(ReadmeServiceCommands PROPERTIES LABELS service TIMEOUT 600)

dem_test(test_lab_api service SOURCES test_lab_api.cpp
  LIBS dem::h5 Boost::headers OpenSSL::Crypto Threads::Threads)
target_compile_definitions(test_lab_api PRIVATE
  DEMD_BIN="$<TARGET_FILE:demd>"
  DEM_CLIENT_BIN="$<TARGET_FILE:dem-client>"
  DEM_WORKER_BIN="$<TARGET_FILE:dem-worker>")
add_dependencies(test_lab_api demd dem-client dem-worker)

# The Slurm executor on the single-host Slurm of deploy/slurm-dev.sh (label slurm): the fixture
# starts it before these tests and stops it after them; they run one at a time (one node).
add_executable(test_slurm test_slurm.cpp)
target_link_libraries(test_slurm PRIVATE dem::h5 Boost::headers OpenSSL::Crypto Threads::Threads
  GTest::gtest GTest::gtest_main)
target_compile_definitions(test_slurm PRIVATE ${DEM_SOURCE_DIR_DEFINE}
  DEMD_BIN="$<TARGET_FILE:demd>"
  DEM_CLIENT_BIN="$<TARGET_FILE:dem-client>"
  DEM_WORKER_BIN="$<TARGET_FILE:dem-worker>")
add_dependencies(test_slurm demd dem-client dem-worker)
gtest_discover_tests(test_slurm DISCOVERY_TIMEOUT 60 PROPERTIES LABELS slurm
  FIXTURES_REQUIRED SlurmDev RESOURCE_LOCK slurm_node TIMEOUT 600)
add_test(NAME SlurmDevStart
  COMMAND bash -c "bash '${PROJECT_SOURCE_DIR}/deploy/slurm-dev.sh' start || echo 'deploy/slurm-dev.sh start failed: the slurm tests skip'")
set_tests_properties(SlurmDevStart PROPERTIES LABELS slurm FIXTURES_SETUP SlurmDev TIMEOUT 600)
add_test(NAME SlurmDevStop COMMAND bash "${PROJECT_SOURCE_DIR}/deploy/slurm-dev.sh" stop)
set_tests_properties(SlurmDevStop PROPERTIES LABELS slurm FIXTURES_CLEANUP SlurmDev TIMEOUT 120)
