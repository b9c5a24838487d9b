# Fuzzing. Always: the replay test (gcc or clang), which runs the seed corpus and every
# crash reproducer through the fuzz entry points. With -DAXISBENCH_FUZZ=ON (clang only, together
# with -DAXISBENCH_SANITIZE=ON for ASan+UBSan): one libFuzzer executable per target,
# fuzz_<target>, and the parsing libraries instrumented for coverage. scripts/fuzz.sh does both.
option(AXISBENCH_FUZZ "Build the libFuzzer targets (clang)" OFF)

add_library(axisbench_fuzz_targets STATIC fuzz_targets.cpp)
target_link_libraries(axisbench_fuzz_targets PUBLIC axisbench_bench PRIVATE axisbench_warnings)

axisbench_test(test_fuzz_replay test_fuzz_replay.cpp LABELS arch)
target_link_libraries(test_fuzz_replay PRIVATE axisbench_fuzz_targets)
target_compile_definitions(test_fuzz_replay PRIVATE AXISBENCH_FUZZ_DIR="${CMAKE_CURRENT_SOURCE_DIR}")

if(AXISBENCH_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "AXISBENCH_FUZZ needs clang (libFuzzer): -DCMAKE_CXX_COMPILER=clang++")
  endif()
  # Coverage feedback for the code under test (the libraries live in other folders: their
  # compile options can still be extended from here). The bench's layers one by one:
  # axisbench_bench is an INTERFACE library that only gathers them.
  foreach(lib axisbench_can axisbench_dronecan axisbench_config axisbench_record
          axisbench_session axisbench_procedures axisbench_emulator axisbench_fuzz_targets)
    target_compile_options(${lib} PRIVATE -fsanitize=fuzzer-no-link)
  endforeach()
  foreach(target dronecan_frames candump_log config_text spec_parsers tune_plan)
    add_executable(fuzz_${target} fuzz_main.cpp)
    target_compile_definitions(fuzz_${target} PRIVATE AXISBENCH_FUZZ_TARGET=${target})
    target_compile_options(fuzz_${target} PRIVATE -fsanitize=fuzzer)
    target_link_options(fuzz_${target} PRIVATE -fsanitize=fuzzer)
    target_link_libraries(fuzz_${target} PRIVATE axisbench_fuzz_targets axisbench_warnings)
  endforeach()
endif()
