# control/: pure computation (internal model, predictor, control law, reference generator, gain
# design, baselines). No I/O, no clock, no threads, no logging.
add_library(axisbench_control
  src/axis_model.cpp
  src/axis_controller.cpp
  src/gain_design.cpp
  src/adrc_emc_controller.cpp
  src/cascade_pid_controller.cpp
  src/linear_adrc_controller.cpp
  src/controller_factory.cpp
  src/controller_kind.cpp
  src/loop_margins.cpp
  src/loop_noise.cpp
  src/internal_model.cpp
  src/rig_identification.cpp
  src/gain_search.cpp)
target_include_directories(axisbench_control PUBLIC include)
target_link_libraries(axisbench_control PUBLIC Eigen3::Eigen PRIVATE axisbench_warnings)
