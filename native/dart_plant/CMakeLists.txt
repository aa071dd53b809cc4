# libmarsnav_dart.so: the SDF world in ign-physics5 + dartsim (Gazebo Fortress's physics layer),
# with a C ABI for ctypes (marsnav/sim/dart.py). Debian 12 packages: libignition-physics-dev,
# libignition-physics5-dartsim-plugin5, libsdformat-dev.
#
#   cmake -S native/dart_plant -B native/dart_plant/build -DCMAKE_BUILD_TYPE=Release
#   cmake --build native/dart_plant/build -j
cmake_minimum_required(VERSION 3.16)
project(marsnav_dart LANGUAGES CXX)

if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)

# pkg-config rather than the ignition CMake configs: these .pc files are what the Debian
# packages promise, and they need no ignition-cmake at configure time.
find_package(PkgConfig REQUIRED)
# ignition-physics5-dartsim: the dartsim plugin's RetrieveWorld feature and the DART headers (the
# contacts of a step are read from DART's collision result).
# ode: DART's collision detector, whose error handlers the library replaces (its defaults abort).
pkg_check_modules(GZ REQUIRED IMPORTED_TARGET ignition-physics5 ignition-physics5-dartsim
                  ignition-plugin1-loader sdformat12 ode)

add_library(marsnav_dart SHARED src/marsnav_dart.cpp)
target_include_directories(marsnav_dart PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(marsnav_dart PRIVATE PkgConfig::GZ)
# Only the C ABI is exported: no C++ symbol of ours can clash with another library in Python.
set_target_properties(marsnav_dart PROPERTIES
  CXX_VISIBILITY_PRESET hidden
  VISIBILITY_INLINES_HIDDEN ON
  LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
target_compile_options(marsnav_dart PRIVATE -Wall -Wextra)
target_link_options(marsnav_dart PRIVATE -Wl,--no-undefined)
