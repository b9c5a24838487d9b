# bench/: the application: config, profiles, sessions, metrics, CLI.
# The config on its own, so the plant-emulator executable reads the same TOML.
add_library(axisbench_config src/config.cpp)
target_include_directories(axisbench_config PUBLIC include)
target_link_libraries(axisbench_config
  PUBLIC axisbench_control axisbench_devices axisbench_emulator axisbench_rigbus
         nlohmann_json::nlohmann_json fmt::fmt
  PRIVATE tomlplusplus::tomlplusplus axisbench_warnings)

add_library(axisbench_bench
  src/profile.cpp
  src/session_row.cpp
  src/session_csv.cpp
  src/session_files.cpp
  src/session_budget.cpp
  src/threads.cpp
  src/recorder.cpp
  src/rig_target.cpp
  src/calibration_accumulator.cpp
  src/session_monitors.cpp
  src/bench_session.cpp
  src/session_runner.cpp
  src/session_checks.cpp
  src/session_reader.cpp
  src/report.cpp
  src/tune.cpp
  src/identify.cpp
  src/metrics.cpp
  src/controller_design.cpp
  src/simulation.cpp
  src/cli.cpp)
target_include_directories(axisbench_bench PUBLIC include)
target_compile_definitions(axisbench_bench PRIVATE AXISBENCH_VERSION="${AXISBENCH_VERSION_STRING}"
  AXISBENCH_SCRIPTS_DIR="${CMAKE_SOURCE_DIR}/scripts")
target_link_libraries(axisbench_bench
  PUBLIC axisbench_config axisbench_transport axisbench_dronecan
  PRIVATE CLI11::CLI11 spdlog::spdlog tomlplusplus::tomlplusplus axisbench_warnings)

add_executable(axisbench src/main.cpp)
target_link_libraries(axisbench PRIVATE axisbench_bench axisbench_warnings)
