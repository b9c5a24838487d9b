# bench/: the application. Each folder is a layer; a layer links only those below it:
#   cli -> {live, procedures} -> {session, analysis} -> record -> config -> platform
#       -> plant_emulator -> control / drivers
# (README.md, "Layout"; scripts/check-layers.sh checks every include and link against it).

# The config schema, TOML in and out, overrides and validation; the plant-emulator program
# reads the same TOML through it.
add_library(axisbench_config
  config/src/config_keys.cpp
  config/src/config_key_builders.cpp
  config/src/config_load.cpp
  config/src/config_validate.cpp
  config/src/config_output.cpp
  config/src/config_params.cpp
  config/src/emulator_config.cpp
  config/src/allocation_table.cpp
  config/src/spec_args.cpp
  config/src/design_check.cpp)
target_include_directories(axisbench_config PUBLIC config/include)
target_link_libraries(axisbench_config
  PUBLIC axisbench_control axisbench_devices axisbench_emulator axisbench_rigbus
         nlohmann_json::nlohmann_json fmt::fmt
  PRIVATE tomlplusplus::tomlplusplus axisbench_platform axisbench_warnings)

# The process's threads and their scheduling (helper threads, as measured).
add_library(axisbench_platform platform/src/threads.cpp platform/src/interface_lock.cpp
  platform/src/files.cpp)
target_include_directories(axisbench_platform PUBLIC platform/include)
target_link_libraries(axisbench_platform PUBLIC nlohmann_json::nlohmann_json
  PRIVATE axisbench_warnings)

# What a session leaves on disk: rows, CSV, the recorder thread, session folders and
# session.json, reading them back, and the metrics over rows.
add_library(axisbench_record
  record/src/session_row.cpp
  record/src/session_csv.cpp
  record/src/metrics.cpp
  record/src/recorder.cpp
  record/src/session_files.cpp
  record/src/session_reader.cpp)
target_include_directories(axisbench_record PUBLIC record/include)
target_compile_definitions(axisbench_record PRIVATE AXISBENCH_VERSION="${AXISBENCH_VERSION_STRING}")
target_link_libraries(axisbench_record
  PUBLIC axisbench_config axisbench_platform axisbench_rigbus axisbench_can
  PRIVATE spdlog::spdlog axisbench_warnings)

# The one session loop: state dispatch, calibration, monitors, the loop clock, target
# profiles, the rig connection (built-in emulator or SocketCAN), input checks and budgets.
add_library(axisbench_session
  session/src/profile.cpp
  session/src/excitation.cpp
  session/src/rig_connection.cpp
  session/src/calibration_accumulator.cpp
  session/src/session_monitors.cpp
  session/src/session_budget.cpp
  session/src/session_checks.cpp
  session/src/node_report.cpp
  session/src/bench_session.cpp)
target_include_directories(axisbench_session PUBLIC session/include)
target_link_libraries(axisbench_session
  PUBLIC axisbench_record axisbench_config axisbench_platform axisbench_transport
         axisbench_dronecan axisbench_emulator
  PRIVATE axisbench_warnings)

# Reports over recorded sessions, and the one place that calls the python plotting scripts.
add_library(axisbench_analysis analysis/src/report.cpp)
target_include_directories(axisbench_analysis PUBLIC analysis/include)
target_compile_definitions(axisbench_analysis PRIVATE
  AXISBENCH_SCRIPTS_DIR="${CMAKE_SOURCE_DIR}/scripts")
target_link_libraries(axisbench_analysis PUBLIC axisbench_record
  PRIVATE tomlplusplus::tomlplusplus axisbench_warnings)

# What the commands do: run and calibrate, simulate, tune, identify, the controller design.
add_library(axisbench_procedures
  procedures/src/session_runner.cpp
  procedures/src/session_json.cpp
  procedures/src/simulation.cpp
  procedures/src/controller_design.cpp
  procedures/src/design.cpp
  procedures/src/tune.cpp
  procedures/src/tune_search.cpp
  procedures/src/search_front.cpp
  procedures/src/identify.cpp
  procedures/src/commissioning.cpp)
target_include_directories(axisbench_procedures PUBLIC procedures/include)
target_link_libraries(axisbench_procedures
  PUBLIC axisbench_session axisbench_analysis axisbench_record axisbench_config
  PRIVATE spdlog::spdlog tomlplusplus::tomlplusplus axisbench_warnings)

# The live view (--live): the HTTP + WebSocket server (Boost.Beast, header-only) on a helper
# thread, fed by the loop through a lock-free ring; the page built in.
find_package(Threads REQUIRED)
add_library(axisbench_live live/src/live_server.cpp live/src/live_page.cpp
  live/src/report_server.cpp)
target_include_directories(axisbench_live PUBLIC live/include)
target_link_libraries(axisbench_live PUBLIC axisbench_session axisbench_record axisbench_config
  PRIVATE axisbench_platform Boost::headers Threads::Threads fmt::fmt axisbench_warnings)

# The command line: the table of subcommands (commands/, one file each), their shared options,
# console output, exit codes, signals.
add_library(axisbench_cli cli/src/cli.cpp cli/src/options.cpp cli/src/console.cpp
  cli/src/session_command.cpp cli/src/commissioning_command.cpp
  cli/src/live_option.cpp cli/src/commands/simulate.cpp cli/src/commands/config.cpp
  cli/src/commands/run.cpp cli/src/commands/calibrate.cpp
  cli/src/commands/tune.cpp cli/src/commands/identify.cpp
  cli/src/commands/report.cpp cli/src/commands/decode.cpp cli/src/commands/design.cpp
  cli/src/commands/nodes.cpp cli/src/commands/param.cpp)
target_include_directories(axisbench_cli PUBLIC cli/include PRIVATE cli/src)
target_link_libraries(axisbench_cli PUBLIC axisbench_procedures axisbench_live
  PRIVATE CLI11::CLI11 spdlog::spdlog axisbench_warnings)

# Everything, for the tests.
add_library(axisbench_bench INTERFACE)
target_link_libraries(axisbench_bench INTERFACE axisbench_cli)

add_executable(axisbench cli/src/main.cpp)
target_link_libraries(axisbench PRIVATE axisbench_cli axisbench_warnings)

# The emulated rig on a CAN interface; it reads the bench's TOML, so it lives at this level.
add_executable(plant-emulator cli/src/plant_emulator_main.cpp)
target_link_libraries(plant-emulator PRIVATE axisbench_emulator axisbench_config
  axisbench_record axisbench_transport CLI11::CLI11 fmt::fmt axisbench_warnings)
# The exit statuses (exit_status.hpp, header-only constants) are the bench's.
target_include_directories(plant-emulator PRIVATE cli/include)
