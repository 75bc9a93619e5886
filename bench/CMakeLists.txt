# Whether the first two CPUs are independent cores (printed by bench/vs-lammps).
add_executable(core-probe core_probe.cpp)
find_package(Threads REQUIRED)
target_link_libraries(core-probe PRIVATE Threads::Threads)
