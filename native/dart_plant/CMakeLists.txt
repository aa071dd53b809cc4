# libmarsnav_dart.so: the SDF world in ign-physics5 + dartsim (Gazebo Fortress's physics layer),
# with a C ABI for ctypes (marsnav/sim/dart.py). Debian 12 packages: libignition-physics-dev,
# libignition-physics5-dartsim-plugin5, libsdformat-dev (and libode-dev, cmake, g++, pkg-config).
#
# Two ways in, one build:
#
# * a checkout (`make dart`), the library in the build tree, where marsnav looks for it:
#     cmake -S native/dart_plant -B native/dart_plant/build -DCMAKE_BUILD_TYPE=Release
#     cmake --build native/dart_plant/build -j
# * the wheel (`pip install .`, `python -m build`): scikit-build-core configures this project
#   (pyproject.toml's [tool.scikit-build]) and installs the library into the package, as
#   marsnav/_native/libmarsnav_dart.so.
#
# The library is optional: without the packages (pkg-config finds none of them) nothing is
# built, the configure step says which are missing, and the wheel holds no library (marsnav's
# `--physics dart` then names the packages to install). -DMARSNAV_DART=OFF skips it on purpose;
# -DMARSNAV_DART=ON makes missing packages an error (for a build that must have it).
cmake_minimum_required(VERSION 3.16)
# No language yet: a machine without the packages (or without g++) configures, builds nothing.
project(marsnav_dart LANGUAGES NONE)

set(MARSNAV_DART AUTO CACHE STRING "Build libmarsnav_dart: AUTO (if the packages are found), ON (required) or OFF")
set_property(CACHE MARSNAV_DART PROPERTY STRINGS AUTO ON OFF)

if(MARSNAV_DART STREQUAL "OFF")
  message(STATUS "marsnav: libmarsnav_dart is not built (MARSNAV_DART=OFF)")
  return()
endif()

# pkg-config rather than the ignition CMake configs: these .pc files are what the Debian
# packages promise, and they need no ignition-cmake at configure time.
# ignition-physics5-dartsim: the dartsim plugin's RetrieveWorld feature and the DART headers (the
# contacts of a step are read from DART's collision result).
# ode: DART's collision detector, whose error handlers the library replaces (its defaults abort).
set(_modules ignition-physics5 ignition-physics5-dartsim ignition-plugin1-loader sdformat12 ode)
set(_missing "")
find_package(PkgConfig QUIET)
if(PKG_CONFIG_FOUND)
  foreach(_module IN LISTS _modules)
    string(MAKE_C_IDENTIFIER "${_module}" _id)
    pkg_check_modules(_MARSNAV_${_id} QUIET ${_module})
    if(NOT _MARSNAV_${_id}_FOUND)
      list(APPEND _missing ${_module})
    endif()
  endforeach()
else()
  list(APPEND _missing pkg-config)
endif()
include(CheckLanguage)
check_language(CXX)
if(NOT CMAKE_CXX_COMPILER)
  list(APPEND _missing "a C++ compiler")
endif()
if(_missing)
  list(JOIN _missing ", " _missing)
  set(_why "not found: ${_missing} (Debian 12: apt-get install libignition-physics-dev "
           "libignition-physics5-dartsim-plugin5 libsdformat-dev libode-dev g++ pkg-config)")
  string(CONCAT _why ${_why})
  if(MARSNAV_DART STREQUAL "ON")
    message(FATAL_ERROR "marsnav: libmarsnav_dart needs ign-physics5, sdformat12 and ODE; ${_why}")
  endif()
  message(WARNING "marsnav: libmarsnav_dart (the DART physics back end, `--physics dart`) is not "
                  "built; ${_why}")
  return()
endif()

enable_language(CXX)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
pkg_check_modules(GZ REQUIRED IMPORTED_TARGET ${_modules})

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

# The wheel's copy (scikit-build-core installs into the wheel's platlib; a checkout's
# `make dart` never installs). Debian's libraries are in the system's search path: no RPATH.
install(TARGETS marsnav_dart LIBRARY DESTINATION marsnav/_native COMPONENT marsnav_dart)
