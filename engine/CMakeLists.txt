add_library(dem_engine
  particles.cpp
  neighbour_list.cpp
  simulation.cpp
  force_loop.cpp
  isa.cpp
  kernels.cpp
  scatter_plan.cpp
  simulation_state.cpp
  simulation_measures.cpp
  loads.cpp
  observables.cpp
  restitution.cpp
  timestep.cpp
  setup.cpp)
add_library(dem::engine ALIAS dem_engine)
target_include_directories(dem_engine PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(dem_engine PUBLIC OpenMP::OpenMP_CXX)
# -fno-math-errno lets sqrt vectorise (the engine never reads errno); -fno-trapping-math lets the
# contact law's conditional divisions be computed for every lane and selected (the results are
# the same; only masked AVX-512 could do without it). Neither changes a value.
target_compile_options(dem_engine PRIVATE -fno-math-errno -fno-trapping-math
  $<$<CONFIG:Release>:-O3>)
add_subdirectory(analysis)
add_subdirectory(protocol)
# The kernels are tuned for Zen 3 (what GCC 12's -march=native picks on a Zen 5 EPYC, a CPU it
# has no name for): the generic tuning spills the AVX-512 geometry loop's indices to the stack. Tuning changes the
# instruction schedule and register use only, never the instruction set or a value.
if(NOT DEM_NATIVE AND CMAKE_SYSTEM_PROCESSOR MATCHES "^(x86_64|AMD64)$")
  set_source_files_properties(kernels.cpp PROPERTIES COMPILE_OPTIONS -mtune=znver3)
endif()
