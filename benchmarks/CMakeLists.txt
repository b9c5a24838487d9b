# Google Benchmark programs: figures, not tests (never run by CTest).
add_executable(bench_core bench_core.cpp)
target_link_libraries(bench_core PRIVATE axisbench_bench benchmark::benchmark axisbench_warnings)
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/codec.cmake AND NOT AXISBENCH_SKIP_dronecan)
  include(${CMAKE_CURRENT_SOURCE_DIR}/codec.cmake)
endif()
