cmake_minimum_required(VERSION 3.18)
project(latentctl LANGUAGES CXX VERSION 0.1.0)

# The C++ core depends only on Debian packages (Eigen, urdfdom, tinyxml); the Python module is a thin
# pybind11 layer over it. `-DLATENTCTL_BUILD_PYTHON=OFF -DLATENTCTL_BUILD_TESTS=ON` builds the core and its
# ctest suite without Python.
option(LATENTCTL_BUILD_PYTHON "Build the pybind11 module latentctl._core" ON)
option(LATENTCTL_BUILD_TESTS "Build the C++ ctest suite" OFF)
# The package builds from source on the machine that uses it, so it may use that CPU's vector units (the
# network oracle's matrix products run ~4x faster with AVX-512 than with the SSE2 baseline). Turn off to
# build a portable binary.
option(LATENTCTL_NATIVE "Compile for the building machine's CPU (-march=native)" ON)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
# Debian's urdfdom config ships no version file: no version may be requested here. The Debian path comes
# first so that a pip-installed (cmeel) urdfdom in the same environment is never picked up.
find_package(urdfdom REQUIRED PATHS /usr/lib/${CMAKE_LIBRARY_ARCHITECTURE}/urdfdom/cmake NO_DEFAULT_PATH)
find_path(TINYXML_INCLUDE_DIR tinyxml.h REQUIRED)
find_library(TINYXML_LIBRARY tinyxml REQUIRED)
find_package(Threads REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(IPOPT REQUIRED IMPORTED_TARGET ipopt)

# Hidden symbols: the module exports no Eigen (or other) template instances, so a library loaded globally
# before it (eigenpy, hpp-centroidal-dynamics) cannot have its instances bound to ours, or ours to its.
set(CMAKE_CXX_VISIBILITY_PRESET hidden)
set(CMAKE_VISIBILITY_INLINES_HIDDEN ON)

add_library(latentctl_core STATIC
  cpp/src/urdf_parser.cpp
  cpp/src/srdf_parser.cpp
  cpp/src/robot_model.cpp
  cpp/src/kinematics.cpp
  cpp/src/dynamics.cpp
  cpp/src/inverse_kinematics.cpp
  cpp/src/parallel.cpp
  cpp/src/batch.cpp
  cpp/src/dense_solvers.cpp
  cpp/src/statics.cpp
  cpp/src/stability.cpp
  cpp/src/stability_gradient.cpp
  cpp/src/feasible_region.cpp
  cpp/src/ipopt_backend.cpp
  cpp/src/network.cpp
)
target_include_directories(latentctl_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/cpp/include)
target_include_directories(latentctl_core PRIVATE ${TINYXML_INCLUDE_DIR})
target_link_libraries(latentctl_core PUBLIC Eigen3::Eigen Threads::Threads
                      PRIVATE urdfdom::urdfdom_model ${TINYXML_LIBRARY} PkgConfig::IPOPT)
target_compile_definitions(latentctl_core PUBLIC EIGEN_MPL2_ONLY)
target_compile_options(latentctl_core PRIVATE -Wall -Wextra)
if(LATENTCTL_NATIVE)
  target_compile_options(latentctl_core PUBLIC -march=native)
endif()

if(LATENTCTL_BUILD_PYTHON)
  find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
  find_package(pybind11 CONFIG REQUIRED)
  pybind11_add_module(_core MODULE
    cpp/bindings/module.cpp
    cpp/bindings/expose_robot_model.cpp
    cpp/bindings/expose_stability.cpp
    cpp/bindings/expose_network.cpp
  )
  target_link_libraries(_core PRIVATE latentctl_core)
  target_compile_definitions(_core PRIVATE LATENTCTL_VERSION="${PROJECT_VERSION}")
  install(TARGETS _core DESTINATION latentctl)
endif()

# The maintained-solver comparison (cpp/bench/bench_solvers.cpp, run by scripts/solver_bench.py): Clp from
# Debian (coinor-libclp-dev), eiquadprog and proxsuite from PyPI (their CMake files under the environment's
# cmeel.prefix, found through CMAKE_PREFIX_PATH). Not part of the package.
option(LATENTCTL_BUILD_SOLVER_BENCH "Build the benchmark of the dense solvers against Clp, eiquadprog and ProxQP" OFF)
if(LATENTCTL_BUILD_SOLVER_BENCH)
  find_package(PkgConfig REQUIRED)
  pkg_check_modules(CLP REQUIRED IMPORTED_TARGET clp)
  find_package(eiquadprog CONFIG REQUIRED)
  find_package(proxsuite CONFIG REQUIRED)
  add_executable(bench_solvers cpp/bench/bench_solvers.cpp)
  target_link_libraries(bench_solvers PRIVATE latentctl_core PkgConfig::CLP eiquadprog::eiquadprog proxsuite::proxsuite)
  target_compile_options(bench_solvers PRIVATE -Wno-maybe-uninitialized)
endif()

if(LATENTCTL_BUILD_TESTS)
  enable_testing()
  # doctest (Debian: doctest-dev, header-only) is needed only for the tests.
  find_package(doctest REQUIRED)
  set(LATENTCTL_ROBOT_DATA_DIR "" CACHE PATH "example-robot-data robots/ directory for the ANYmal tests")
  foreach(suite kinematics dynamics statics dense_solvers network)
    add_executable(test_${suite} cpp/tests/test_${suite}.cpp)
    target_link_libraries(test_${suite} PRIVATE latentctl_core doctest::doctest)
    target_compile_definitions(test_${suite} PRIVATE LATENTCTL_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/cpp/tests/data")
    # -Wno-maybe-uninitialized: GCC 12 flags Eigen's own AVX-512 reductions, not our code
    target_compile_options(test_${suite} PRIVATE -Wall -Wextra -Wno-maybe-uninitialized)
  endforeach()
  add_test(NAME kinematics_toy COMMAND test_kinematics ${CMAKE_CURRENT_SOURCE_DIR}/cpp/tests/data/toy_quadruped.urdf)
  add_test(NAME statics_toy COMMAND test_statics --test-case=toy:*)
  add_test(NAME dense_solvers COMMAND test_dense_solvers)
  add_test(NAME network COMMAND test_network)
  add_test(NAME dynamics_toy COMMAND test_dynamics)
  if(LATENTCTL_ROBOT_DATA_DIR)
    add_test(NAME kinematics_anymal_b COMMAND test_kinematics
      ${LATENTCTL_ROBOT_DATA_DIR}/anymal_b_simple_description/robots/anymal.urdf
      ${LATENTCTL_ROBOT_DATA_DIR}/anymal_b_simple_description/srdf/anymal.srdf 30.4753974620)
    add_test(NAME kinematics_anymal_c COMMAND test_kinematics
      ${LATENTCTL_ROBOT_DATA_DIR}/anymal_c_simple_description/urdf/anymal.urdf
      ${LATENTCTL_ROBOT_DATA_DIR}/anymal_c_simple_description/srdf/anymal.srdf 52.13485)
    add_test(NAME statics_anymal_c COMMAND test_statics "--test-case=ANYmal C:*")
    set_tests_properties(statics_anymal_c PROPERTIES ENVIRONMENT "LATENTCTL_ROBOT_DATA_DIR=${LATENTCTL_ROBOT_DATA_DIR}")
  endif()
endif()
