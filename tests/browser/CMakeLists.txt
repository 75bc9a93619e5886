# The dashboard (server/dashboard/) in Debian's headless chromium against a real demd:
# tests/browser/test_dashboard.py. Exit 77 (skipped) when chromium is not installed.
add_test(NAME DashboardBrowser COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test_dashboard.py)
set_tests_properties(DashboardBrowser PROPERTIES
  ENVIRONMENT "DEMD_BIN=$<TARGET_FILE:demd>;DEM_WORKER_BIN=$<TARGET_FILE:dem-worker>;DASHBOARD_ARTIFACTS=${PROJECT_BINARY_DIR}/dashboard-screenshots"
  LABELS browser
  TIMEOUT 300
  SKIP_RETURN_CODE 77)
