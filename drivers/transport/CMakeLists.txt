# axisbench_transport: the CAN transport interface and its two implementations, SocketCAN
# (through Boost.Asio) and an in-process bus for the built-in emulator and tests; the rtnetlink
# interface checks of SocketCAN (can_link).
add_library(axisbench_transport src/transport.cpp src/inprocess_bus.cpp src/socketcan.cpp
  src/can_link.cpp)
target_include_directories(axisbench_transport PUBLIC include)
target_link_libraries(axisbench_transport PUBLIC axisbench_can Boost::headers Threads::Threads
  PRIVATE axisbench_warnings fmt::fmt)
