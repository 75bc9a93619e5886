# Whether the first two CPUs are independent cores (printed by bench/vs-lammps).
add_executable(core-probe core_probe.cpp)
