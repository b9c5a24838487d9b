# Google Benchmark programs: figures, not tests (never run by CTest).
add_executable(bench_core bench_core.cpp)
target_link_libraries(bench_core PRIVATE axisbench_bench benchmark::benchmark axisbench_warnings)
include(${CMAKE_CURRENT_SOURCE_DIR}/codec.cmake)
