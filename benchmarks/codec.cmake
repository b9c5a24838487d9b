# bench_codec: Google Benchmark of the DroneCAN codec (encode/decode per message, split and
# reassembly of a multi-frame RawIMU transfer). Included from benchmarks/CMakeLists.txt.
add_executable(bench_codec ${CMAKE_CURRENT_LIST_DIR}/bench_codec.cpp)
target_link_libraries(bench_codec PRIVATE axisbench_dronecan benchmark::benchmark
  axisbench_warnings)
