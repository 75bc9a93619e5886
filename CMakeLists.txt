cmake_minimum_required(VERSION 3.20)
project(demd VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(DEM_SANITIZE "Build with -fsanitize=address,undefined" OFF)
option(DEM_BUILD_TESTS "Build the tests" ON)
option(DEM_BUILD_BENCH "Build the benchmarks" ON)
# The engine's kernels are compiled for each vector path (portable, AVX2, AVX-512) and the best
# one the CPU has runs (engine/isa.hpp): the binaries run on any x86-64. DEM_NATIVE compiles the
# rest for the build machine's CPU too (the binaries then run only on CPUs like it).
# -ffp-contract=off keeps every path the same bits (no fused multiply-adds).
option(DEM_NATIVE "Optimise everything for the build machine's CPU (-march=native)" OFF)

# Warnings are errors everywhere in the project (not in system headers).
add_compile_options(-Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion -Werror
  -ffp-contract=off)
if(DEM_NATIVE)
  add_compile_options(-march=native)
endif()
option(DEM_FUZZ "Build the libFuzzer targets of tests/fuzz (needs clang)" OFF)
if(DEM_FUZZ)
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer -g)
  add_link_options(-fsanitize=address,undefined)
endif()
if(DEM_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(nlohmann_json 3 REQUIRED)
find_package(Threads REQUIRED)

if(DEM_FUZZ)
  # The fuzz targets read what clients send: the spec and packing readers (proto) and the
  # daemon's request handling (which reads result files: h5). The engine and the worker are not
  # built.
  find_package(HDF5 REQUIRED COMPONENTS C)
  add_subdirectory(proto)
  add_subdirectory(server/h5)
  add_subdirectory(server/daemon)
  add_subdirectory(tests/fuzz)
  return()
endif()

find_package(OpenMP REQUIRED)
find_package(HDF5 REQUIRED COMPONENTS C)

add_subdirectory(engine)
add_subdirectory(proto)
add_subdirectory(server)
add_subdirectory(client)

if(DEM_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()
if(DEM_BUILD_BENCH)
  add_subdirectory(bench)
endif()
