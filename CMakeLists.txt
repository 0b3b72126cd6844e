# qpik's native extension, qpik._native (built by scikit-build-core; see pyproject.toml).
cmake_minimum_required(VERSION 3.18...3.31)

# A missing C++ compiler is the most common build failure: say so in one line, before
# project() prints CMake's generic compiler-detection wall. NOTICE is printed unwrapped.
function(qpik_no_compiler why)
  message(NOTICE "qpik: ${why}; building qpik's native extension needs a C++17 compiler (install g++ or clang++, or set CXX)")
  message(FATAL_ERROR "qpik: no C++ compiler")
endfunction()
if(DEFINED ENV{CXX} AND NOT "$ENV{CXX}" STREQUAL "")
  find_program(QPIK_CXX "$ENV{CXX}")
  if(NOT QPIK_CXX)
    qpik_no_compiler("the C++ compiler CXX=$ENV{CXX} was not found")
  endif()
elseif(NOT DEFINED CMAKE_CXX_COMPILER)
  find_program(QPIK_CXX NAMES c++ g++ clang++)
  if(NOT QPIK_CXX)
    qpik_no_compiler("no C++ compiler (c++, g++, clang++) was found")
  endif()
endif()

project(qpik_native LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Python 3.10 REQUIRED COMPONENTS Interpreter Development.Module)

# nanobind: from the (isolated) build environment's nanobind package.
execute_process(
  COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
  OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE nanobind_ROOT)
find_package(nanobind CONFIG REQUIRED)

# MuJoCo's headers: from the mujoco Python package of the build environment (mujoco-core in
# build-system.requires, pinned to the runtime version). The library itself is not linked:
# at import the extension binds to the libmujoco the `mujoco` package has loaded (see
# src/native/mj.cpp), so there is exactly one MuJoCo in the process.
execute_process(
  COMMAND "${Python_EXECUTABLE}" -c
    "import importlib.util, os; s = importlib.util.find_spec('mujoco'); print(os.path.dirname(s.origin))"
  OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE QPIK_MUJOCO_DIR RESULT_VARIABLE _mj_rc)
if(NOT _mj_rc EQUAL 0 OR NOT EXISTS "${QPIK_MUJOCO_DIR}/include/mujoco/mujoco.h")
  message(FATAL_ERROR "qpik: MuJoCo headers not found (looked for the mujoco Python package's include/mujoco/mujoco.h from ${Python_EXECUTABLE}); install mujoco-core in the build environment")
endif()
message(STATUS "qpik: MuJoCo headers from ${QPIK_MUJOCO_DIR}/include")

nanobind_add_module(_native NB_STATIC NOMINSIZE
  src/native/module.cpp
  src/native/mj.cpp
  src/native/qp.cpp
  src/native/tick.cpp
  src/native/sources.cpp
  src/native/layout.cpp
  src/native/bind_kernels.cpp
  src/native/collision.cpp
  src/native/hierarchy.cpp
  src/native/pose.cpp
  src/native/batch.cpp
  src/native/targets.cpp
  src/native/result_obj.cpp)
target_include_directories(_native PRIVATE "${QPIK_MUJOCO_DIR}/include" src/native)
# Same rounding as numba/mink's C: no fused multiply-adds, no fast-math reassociation.
target_compile_options(_native PRIVATE -ffp-contract=off -fno-fast-math -Wall -Wextra)
find_package(Threads REQUIRED)
target_link_libraries(_native PRIVATE ${CMAKE_DL_LIBS} Threads::Threads)

install(TARGETS _native LIBRARY DESTINATION qpik)
