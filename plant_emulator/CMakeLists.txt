# plant_emulator/: rig physics, IMU and ESC models, fault injection.
add_library(axisbench_emulator src/rig_model.cpp src/imu_model.cpp src/emulated_rig.cpp
  src/fault_spec.cpp src/rig_nodes.cpp src/node_set.cpp src/node_messages.cpp
  src/node_param_store.cpp src/static_nodes.cpp src/firmware_nodes.cpp src/periph_board.cpp
  src/ap_periph_nodes.cpp src/am32_nodes.cpp src/periph_sensors.cpp)
target_include_directories(axisbench_emulator PUBLIC include)
target_link_libraries(axisbench_emulator PUBLIC axisbench_control axisbench_devices Boost::headers
  axisbench_rigbus
  PRIVATE axisbench_warnings)
