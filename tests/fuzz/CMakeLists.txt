# libFuzzer targets (configure with clang and -DDEM_FUZZ=ON: deploy/fuzz.sh), run with seed
# corpora in corpus/<target>/. Every project library is built with coverage for the fuzzer and
# AddressSanitizer + UndefinedBehaviorSanitizer.
find_package(Boost 1.74 REQUIRED)
foreach(target jsonrpc_line http_request job_spec packing_text)
  add_executable(fuzz_${target} fuzz_${target}.cpp)
  target_link_options(fuzz_${target} PRIVATE -fsanitize=fuzzer)
endforeach()
target_link_libraries(fuzz_jsonrpc_line PRIVATE dem::daemon_lib)
target_link_libraries(fuzz_http_request PRIVATE dem::daemon_lib Boost::headers)
target_link_libraries(fuzz_job_spec PRIVATE dem::proto)
target_link_libraries(fuzz_packing_text PRIVATE dem::proto)
