# The cpe firmware for the mbed LPC1768. Works with two flavours of Mbed, told apart by what is
# checked out in ./mbed-os:
#   * Mbed OS 6 (mbed-os.lib) with Mbed CLI 2:   mbed-tools deploy && mbed-tools compile -m LPC1768 -t GCC_ARM
#   * Mbed CE (community edition, a git clone):  cmake -B build -GNinja -DMBED_TARGET=LPC1768 && ninja -C build cpe-fw
# The portable C core (cpe_wire, cpe_cmd, cpe_drive .c/.h) lives one directory up, shared with
# the host tests.
cmake_minimum_required(VERSION 3.19.0)

set(MBED_PATH ${CMAKE_CURRENT_SOURCE_DIR}/mbed-os CACHE INTERNAL "")
set(APP_TARGET cpe-fw)
set(CPE_CORE_DIR ${CMAKE_CURRENT_SOURCE_DIR}/..)

if(EXISTS ${MBED_PATH}/tools/cmake/mbed_project_setup.cmake)
    set(MBED_APP_JSON_PATH mbed_app.json)
    include(${MBED_PATH}/tools/cmake/mbed_toolchain_setup.cmake)
    project(${APP_TARGET} LANGUAGES C CXX ASM)
    include(mbed_project_setup)
else()
    set(MBED_CONFIG_PATH ${CMAKE_CURRENT_BINARY_DIR} CACHE INTERNAL "")
    include(${MBED_PATH}/tools/cmake/app.cmake)
    project(${APP_TARGET})
endif()

add_subdirectory(${MBED_PATH})

add_executable(${APP_TARGET})
target_sources(${APP_TARGET}
    PRIVATE
        main.cpp
        ${CPE_CORE_DIR}/cpe_wire.c
        ${CPE_CORE_DIR}/cpe_cmd.c
        ${CPE_CORE_DIR}/cpe_drive.c
)
target_include_directories(${APP_TARGET} PRIVATE ${CPE_CORE_DIR})
target_link_libraries(${APP_TARGET} PRIVATE mbed-os)
mbed_set_post_build(${APP_TARGET})
