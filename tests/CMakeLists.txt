include(GoogleTest)

# The folder the tests read shipped data from (examples/, data/).
set(DEM_SOURCE_DIR_DEFINE DEM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# dem_test(NAME LABEL SOURCES... LIBS ...): one GoogleTest executable under a ctest label.
function(dem_test name label)
  cmake_parse_arguments(T "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gtest GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE ${DEM_SOURCE_DIR_DEFINE})
  gtest_discover_tests(${name} PROPERTIES LABELS ${label} DISCOVERY_TIMEOUT 60)
endfunction()

add_subdirectory(unit)
add_subdirectory(physics)
add_subdirectory(service)
add_subdirectory(python)
add_subdirectory(openapi)
add_subdirectory(browser)
add_subdirectory(portability)
