# demd: the job daemon (docs/service.md). Depends on proto (spec validation) and h5 (reading
# result files); the DEM work runs in dem-worker processes.
find_package(Boost 1.74 REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(OpenSSL REQUIRED COMPONENTS Crypto)

# The files demd serves from its binary (assets.hpp): the dashboard and the OpenAPI document.
file(GLOB dashboard_files CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/server/dashboard/*)
set(asset_pairs "openapi.json=${PROJECT_SOURCE_DIR}/proto/openapi.json")
set(asset_paths ${PROJECT_SOURCE_DIR}/proto/openapi.json ${PROJECT_SOURCE_DIR}/proto/job_spec.schema.json)
string(APPEND asset_pairs "|job_spec.schema.json=${PROJECT_SOURCE_DIR}/proto/job_spec.schema.json")
foreach(f IN LISTS dashboard_files)
  get_filename_component(n ${f} NAME)
  string(APPEND asset_pairs "|dashboard/${n}=${f}")
  list(APPEND asset_paths ${f})
endforeach()
set(embedded_cpp ${PROJECT_BINARY_DIR}/generated/embedded_assets.cpp)
add_custom_command(OUTPUT ${embedded_cpp}
  COMMAND ${CMAKE_COMMAND} "-DASSETS=${asset_pairs}" -DOUT=${embedded_cpp}
          -P ${PROJECT_SOURCE_DIR}/cmake/embed_assets.cmake
  DEPENDS ${asset_paths} ${PROJECT_SOURCE_DIR}/cmake/embed_assets.cmake
  COMMENT "Embedding the dashboard and the OpenAPI document" VERBATIM)

add_library(dem_daemon_lib ${embedded_cpp} assets.cpp
  api.cpp api_files.cpp api_jobs.cpp api_sweeps.cpp config.cpp errors.cpp file_response.cpp
  files.cpp http_range.cpp http_routes.cpp http_server.cpp job_results.cpp job_object.cpp
  job_store.cpp jsonrpc.cpp listener.cpp local_executor.cpp log.cpp metrics.cpp rpc_server.cpp
  job_lifecycle.cpp run_command.cpp scheduler.cpp service.cpp sqlite.cpp sse_session.cpp
  sweep_points.cpp sweep_table.cpp slurm.cpp slurm_executor.cpp sweeps.cpp util.cpp watchers.cpp
  worker_exit.cpp worker_process.cpp worker_supervisor.cpp)
add_library(dem::daemon_lib ALIAS dem_daemon_lib)
target_include_directories(dem_daemon_lib PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(dem_daemon_lib PUBLIC dem::proto dem::h5 Boost::headers SQLite::SQLite3
  OpenSSL::Crypto Threads::Threads)
target_compile_definitions(dem_daemon_lib PUBLIC
  BOOST_ASIO_NO_DEPRECATED BOOST_BEAST_USE_STD_STRING_VIEW)

add_executable(demd main.cpp)
target_link_libraries(demd PRIVATE dem::daemon_lib)
# demd finds dem-worker beside it (or one folder up) when --worker-binary is not given.
if(TARGET dem-worker)
  get_target_property(_dem_worker_imported dem-worker IMPORTED)
  if(NOT _dem_worker_imported)
    add_dependencies(demd dem-worker)
  endif()
endif()
