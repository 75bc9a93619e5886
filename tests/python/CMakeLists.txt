# The Python client (client/python/demd) against a real demd, and the example notebook
# (examples/notebook/relax-2k.ipynb) run from start to end. Debian's /usr/bin/python3 with
# python3-h5py, python3-matplotlib, python3-nbclient and python3-ipykernel; no network.
set(DEM_PYTHON /usr/bin/python3)
set(DEM_PYTHON_ENV
  "DEMD_BIN=$<TARGET_FILE:demd>"
  "DEM_WORKER_BIN=$<TARGET_FILE:dem-worker>"
  "BUILD_DIR=${PROJECT_BINARY_DIR}"
  "PYTHONPATH=${PROJECT_SOURCE_DIR}/client/python"
  "PYTHONDONTWRITEBYTECODE=1")

add_test(NAME PythonClient
  COMMAND ${DEM_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/test_client.py)
set_tests_properties(PythonClient PROPERTIES
  ENVIRONMENT "${DEM_PYTHON_ENV}" LABELS service TIMEOUT 300)

# Figures into the build folder; --own-daemon: a private demd even when DEMD_URL is set.
add_test(NAME NotebookRelax2k
  COMMAND ${DEM_PYTHON} ${PROJECT_SOURCE_DIR}/examples/notebook/run_notebook.py
    ${CMAKE_CURRENT_BINARY_DIR}/notebook-relax-2k --own-daemon)
set_tests_properties(NotebookRelax2k PROPERTIES
  ENVIRONMENT "${DEM_PYTHON_ENV}" LABELS service TIMEOUT 300)
