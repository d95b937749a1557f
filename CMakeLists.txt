# gsv's compiled core: the extension module gsv._core (C++17, nanobind), sources in
# src/gsv/_native/.
#
# Builds:
# - pip install -e . (scikit-build-core, editable.mode = "inplace"): CMake configures and builds
#   in the source tree and the module lands in src/gsv/ (gitignored), next to the Python sources,
#   so `PYTHONPATH=src python ...` finds it too. After a change here or in src/gsv/_native/,
#   `make` installs again (its stamp depends on these files), which rebuilds the module; there is
#   no rebuild on import (it would need the build's isolated environment, gone after pip).
# - pip install . / a wheel: the module is installed into the wheel's gsv/ package.
# - by hand, without pip (what `make` is not needed for; the module lands in src/gsv/):
#
#     cmake -S . -B build/native -G Ninja -DCMAKE_BUILD_TYPE=Release \
#       -DPython_EXECUTABLE=.venv/bin/python \
#       -Dnanobind_DIR=$(.venv/bin/python -m nanobind --cmake_dir) \
#       && cmake --build build/native
#
#   (any Python with nanobind and numpy installed works in place of .venv/bin/python).
#
# Flags: -O3 (Release) and the compiler's default target (no -march=native: the module must run
# on any x86-64); threads are std::thread (no OpenMP).
cmake_minimum_required(VERSION 3.19...3.30)
project(gsv_core LANGUAGES NONE)

# Without a working C++ compiler gsv installs without its compiled core: everything runs on the
# pure-Python path (gsv.native_available() is False), the reference the kernel is tested against.
include(CheckLanguage)
check_language(CXX)
if(NOT CMAKE_CXX_COMPILER)
  message(WARNING "gsv: no working C++ compiler found, so the compiled core gsv._core is not "
                  "built; gsv runs on its pure-Python path (the same answers; single lookups and "
                  "large batches slower). Install g++ or clang++ and reinstall to build it.")
  return()
endif()
enable_language(CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

find_package(Python 3.11 REQUIRED COMPONENTS Interpreter Development.Module)
# nanobind and the numpy headers are asked of this configure's Python every time, not cached:
# each `pip install -e .` builds in a fresh isolated environment, and an inplace build reuses
# the cache of the previous one (whose environment is gone)
execute_process(
  COMMAND "${Python_EXECUTABLE}" -c "import numpy; print(numpy.get_include())"
  OUTPUT_VARIABLE GSV_NUMPY_INCLUDE OUTPUT_STRIP_TRAILING_WHITESPACE COMMAND_ERROR_IS_FATAL ANY)
if(NOT nanobind_DIR OR NOT EXISTS "${nanobind_DIR}/nanobind-config.cmake")
  execute_process(
    COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
    OUTPUT_VARIABLE _gsv_nanobind_dir OUTPUT_STRIP_TRAILING_WHITESPACE
    COMMAND_ERROR_IS_FATAL ANY)
  set(nanobind_DIR "${_gsv_nanobind_dir}" CACHE PATH "nanobind's CMake directory" FORCE)
endif()
find_package(nanobind CONFIG REQUIRED)
find_package(Threads REQUIRED)

# NOMINSIZE: nanobind would otherwise build with -Os; the kernel wants -O3
nanobind_add_module(_core NOMINSIZE NB_STATIC src/gsv/_native/core.cpp)
target_include_directories(_core PRIVATE "${GSV_NUMPY_INCLUDE}")
target_link_libraries(_core PRIVATE Threads::Threads)
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  # same arithmetic on every machine: no fused multiply-add contraction, no fast-math
  # (-fno-math-errno only lets sin and cos of one angle be one sincos call)
  target_compile_options(_core PRIVATE -ffp-contract=off -fno-fast-math -fno-math-errno
                                       -Wall -Wextra)
endif()

# A build by hand or an editable (inplace) install puts the module into src/gsv/; a wheel
# installs it into the gsv package.
if(NOT DEFINED SKBUILD OR SKBUILD_STATE STREQUAL "editable")
  set_target_properties(_core PROPERTIES
    LIBRARY_OUTPUT_DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}/src/gsv"
    LIBRARY_OUTPUT_DIRECTORY_RELEASE "${CMAKE_CURRENT_SOURCE_DIR}/src/gsv"
    LIBRARY_OUTPUT_DIRECTORY_DEBUG "${CMAKE_CURRENT_SOURCE_DIR}/src/gsv")
endif()
install(TARGETS _core LIBRARY DESTINATION gsv)
