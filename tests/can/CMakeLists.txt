# Unit tests of axisbench_can: frame type and candump -L log I/O.
axisbench_test(test_can test_frame.cpp test_candump.cpp LABELS arch)
target_link_libraries(test_can PRIVATE axisbench_can)
