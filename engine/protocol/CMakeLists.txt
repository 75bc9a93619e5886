# The stages of a job's protocol: relax, tilt, compress, tap (docs/experiments.md).
add_library(dem_protocol
  driver.cpp
  relax.cpp
  tilt.cpp
  compress.cpp
  tap.cpp)
add_library(dem::protocol ALIAS dem_protocol)
target_include_directories(dem_protocol PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(dem_protocol PUBLIC dem::engine dem::analysis)
target_compile_options(dem_protocol PRIVATE -fno-math-errno $<$<CONFIG:Release>:-O3>)
