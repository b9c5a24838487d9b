# devices/: the rig's devices as the bench sees them: mixer and ESC thrust curve, IMU axis
# mapping and the per-step gyro increment. Pure computation; the bus layers build on it.
add_library(axisbench_devices src/mixer.cpp src/imu_link.cpp)
target_include_directories(axisbench_devices PUBLIC include)
target_link_libraries(axisbench_devices PRIVATE axisbench_warnings)
