add_library(dem_analysis
  region.cpp
  radial.cpp
  contacts.cpp
  stress.cpp
  packing_fraction.cpp)
add_library(dem::analysis ALIAS dem_analysis)
target_include_directories(dem_analysis PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(dem_analysis PUBLIC dem::engine)
target_compile_options(dem_analysis PRIVATE $<$<CONFIG:Release>:-O3>)
