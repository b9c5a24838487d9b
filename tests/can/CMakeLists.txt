# Unit tests of axisbench_can: frame type and candump -L log I/O.
include(GoogleTest)
add_executable(test_can
  test_frame.cpp
  test_candump.cpp)
target_link_libraries(test_can PRIVATE axisbench_can GTest::gtest_main axisbench_warnings)
gtest_discover_tests(test_can)
