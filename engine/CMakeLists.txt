add_library(dem_engine
  particles.cpp
  neighbour_list.cpp
  simulation.cpp
  force_loop.cpp
  scatter_plan.cpp
  simulation_state.cpp
  simulation_measures.cpp
  loads.cpp
  observables.cpp
  relaxation.cpp
  restitution.cpp
  timestep.cpp
  setup.cpp)
add_library(dem::engine ALIAS dem_engine)
target_include_directories(dem_engine PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(dem_engine PUBLIC OpenMP::OpenMP_CXX)
# -fno-math-errno lets sqrt vectorise (the engine never reads errno).
target_compile_options(dem_engine PRIVATE -fno-math-errno $<$<CONFIG:Release>:-O3>)
add_subdirectory(analysis)
add_subdirectory(protocol)
