# The OpenAPI document of the HTTP API (proto/openapi.json): well formed, its examples valid, and
# every route it documents answered as it says by a real demd running real jobs
# (tests/openapi/test_openapi.py; Debian's python3 with python3-jsonschema).
add_test(NAME OpenApi COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test_openapi.py)
set_tests_properties(OpenApi PROPERTIES
  ENVIRONMENT "DEMD_BIN=$<TARGET_FILE:demd>;DEM_WORKER_BIN=$<TARGET_FILE:dem-worker>"
  LABELS service
  TIMEOUT 300)
