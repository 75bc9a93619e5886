# dem-worker: runs one job (docs/job-spec.md in, result.h5 and summary.json out).

# The engine version in results: `git describe` of the source tree, taken at every build.
set(DEM_GENERATED_DIR ${PROJECT_BINARY_DIR}/generated)
add_custom_target(dem_git_version
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DVERSION=${PROJECT_VERSION}
          -DOUT=${DEM_GENERATED_DIR}/dem_build_version.hpp -P ${PROJECT_SOURCE_DIR}/cmake/git_version.cmake
  BYPRODUCTS ${DEM_GENERATED_DIR}/dem_build_version.hpp
  COMMENT "git describe for the engine version")

add_library(dem_worker_lib
  job_setup.cpp job_runner.cpp job_run.cpp series.cpp checkpoint.cpp results.cpp
  result_analysis.cpp stages.cpp
  stages/relax.cpp stages/tilt.cpp stages/compress.cpp stages/tap.cpp)
add_dependencies(dem_worker_lib dem_git_version)
target_include_directories(dem_worker_lib PRIVATE ${DEM_GENERATED_DIR})
add_library(dem::worker_lib ALIAS dem_worker_lib)
target_link_libraries(dem_worker_lib PUBLIC dem::engine dem::analysis dem::protocol dem::proto dem::h5)

add_executable(dem-worker worker_main.cpp)
target_link_libraries(dem-worker PRIVATE dem::worker_lib)

