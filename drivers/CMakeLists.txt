# drivers/: CAN frames and logs (can/), transports (transport/), the DroneCAN codec (dronecan/),
# the rig's devices (devices/: mixer, IMU link) and their bus layer (rigbus/).
add_subdirectory(can)
add_subdirectory(dronecan)
add_subdirectory(transport)
add_subdirectory(devices)
add_subdirectory(rigbus)
