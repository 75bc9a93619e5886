# The portable build on emulated older x86-64 CPUs (Nehalem: no AVX; Haswell: AVX2, no AVX-512)
# under qemu-x86_64: tests/portability/test_older_cpus.py. Not for a DEM_NATIVE build, whose
# binaries run only on CPUs like the build machine's; exit 77 (skipped) without qemu-x86_64.
if(NOT DEM_NATIVE AND CMAKE_SYSTEM_PROCESSOR MATCHES "^(x86_64|AMD64)$")
  add_test(NAME OlderCpus
    COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test_older_cpus.py ${PROJECT_BINARY_DIR}
      ${PROJECT_SOURCE_DIR})
  set_tests_properties(OlderCpus PROPERTIES LABELS portability TIMEOUT 600 SKIP_RETURN_CODE 77)
endif()
