# Cross-compiling for an arm64 rig computer (Raspberry Pi class board running Debian) on an
# amd64 Debian machine: Debian's cross compiler (crossbuild-essential-arm64) and the arm64
# builds of the project's libraries installed beside the amd64 ones (multiarch, :arm64
# packages under /usr/lib/aarch64-linux-gnu). scripts/cross-arm64.sh installs both.
#   cmake --preset arm64     (build-arm64/)
set(CMAKE_SYSTEM_NAME Linux)
set(CMAKE_SYSTEM_PROCESSOR aarch64)
set(CMAKE_C_COMPILER aarch64-linux-gnu-gcc)
set(CMAKE_CXX_COMPILER aarch64-linux-gnu-g++)
# The multiarch triplet: find_package looks in /usr/lib/aarch64-linux-gnu/cmake and never in
# the amd64 /usr/lib/x86_64-linux-gnu; arch-independent packages (Eigen, CLI11, nlohmann-json)
# come from /usr/share and /usr/include as for the native build.
set(CMAKE_LIBRARY_ARCHITECTURE aarch64-linux-gnu)
# Target programs (the test programs at gtest_discover_tests time, and under ctest) run through
# qemu-user with the arm64 system's own loader and libraries, at their multiarch paths on the
# host (libc6:arm64 comes with the :arm64 -dev packages: /lib/ld-linux-aarch64.so.1). Not
# `-L /usr/aarch64-linux-gnu`: that pairs the cross toolchain's loader (libc6-arm64-cross
# 2.36-8cross1) with the multiarch libc.so.6 it then finds (libc6:arm64 2.36-9+deb12u15), two
# builds whose private ld.so/libc layout differs, and every program that starts a thread hung
# in pthread_create (walking the stack cache list of the other build: a 3-line std::thread
# program, the recorder of every session, test_transport's bus test).
find_program(AXISBENCH_QEMU_AARCH64 qemu-aarch64 REQUIRED)
set(CMAKE_CROSSCOMPILING_EMULATOR ${AXISBENCH_QEMU_AARCH64})
