# dem::h5: thin RAII wrapper of the HDF5 C API for result files (docs/results.md): dem-worker
# writes them, demd and the tests read them.
add_library(dem_h5 h5_file.cpp)
add_library(dem::h5 ALIAS dem_h5)
target_include_directories(dem_h5 PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(dem_h5 PUBLIC HDF5::HDF5)
