dem_test(test_job_spec unit SOURCES test_job_spec.cpp LIBS dem::proto)
dem_test(test_packing_text unit SOURCES test_packing_text.cpp LIBS dem::proto)
dem_test(test_h5_file unit SOURCES test_h5_file.cpp LIBS dem::h5)
