cmake_minimum_required(VERSION 3.25)
project(facerig VERSION 0.1.0 LANGUAGES C CXX)

# ---- Options ---------------------------------------------------------------
option(FACERIG_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(FACERIG_WERROR "Treat warnings as errors" OFF)
option(FACERIG_BUILD_TESTS "Build unit and integration tests" ON)
option(FACERIG_BUILD_BENCHMARKS "Build Google Benchmark programs" ON)
option(FACERIG_FUZZ "Build libFuzzer targets (needs clang)" OFF)
option(FACERIG_SIM_BACKEND "Build rigd's sim plug-in backend (rigd/sim over hw_sim) and link it into rigd" ON)
set(FACERIG_SHARED_DIR "${CMAKE_SOURCE_DIR}/../shared" CACHE PATH
    "Folder holding ict-facekit/ (read-only data shared beside the checkout)")

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

add_compile_options(-Wall -Wextra -Wshadow -Wnon-virtual-dtor -Wpedantic)
if(FACERIG_WERROR)
  add_compile_options(-Werror)
endif()
if(FACERIG_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

# ---- Dependencies (Debian bookworm packages; deploy/install-deps.sh) ---------
find_package(Threads REQUIRED)
find_package(PkgConfig REQUIRED)
find_package(fmt REQUIRED)
find_package(spdlog REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(Boost 1.74 REQUIRED COMPONENTS system)
find_package(OpenSSL REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(PNG REQUIRED)
find_package(ZLIB REQUIRED)  # CRC-32 of .npz entries (recon/export)
find_package(OpenMesh REQUIRED)
find_package(embree 3 REQUIRED)
find_package(OpenEXR REQUIRED)
find_package(dlib REQUIRED)  # HOG face detector and shape predictor (recon/detect)
find_package(Ceres 2.1 REQUIRED)  # bounded least squares (recon/rig weights)
# OpenCV's core, imgproc and calib3d (recon/mvs: undistortion, pyramids, masks). Debian ships the CMake
# config only in libopencv-dev, which pulls every module (VTK, Qt, GDAL...); the three -dev packages
# suffice, found here.
find_path(OPENCV_INCLUDE_DIR opencv2/core.hpp PATH_SUFFIXES opencv4 REQUIRED)
add_library(facerig_opencv INTERFACE)
target_include_directories(facerig_opencv SYSTEM INTERFACE ${OPENCV_INCLUDE_DIR})
foreach(m core imgproc calib3d)
  find_library(OPENCV_${m}_LIBRARY opencv_${m} REQUIRED)
  target_link_libraries(facerig_opencv INTERFACE ${OPENCV_${m}_LIBRARY})
endforeach()
# CHOLMOD (SuiteSparse) for NICP's sparse Cholesky; Debian ships no CMake config for it.
find_path(CHOLMOD_INCLUDE_DIR cholmod.h PATH_SUFFIXES suitesparse REQUIRED)
find_library(CHOLMOD_LIBRARY cholmod REQUIRED)
add_library(facerig_cholmod INTERFACE)
target_include_directories(facerig_cholmod SYSTEM INTERFACE ${CHOLMOD_INCLUDE_DIR})
target_link_libraries(facerig_cholmod INTERFACE ${CHOLMOD_LIBRARY})
pkg_check_modules(SQLITE3 REQUIRED IMPORTED_TARGET sqlite3)
pkg_check_modules(GPHOTO2 REQUIRED IMPORTED_TARGET libgphoto2)
pkg_check_modules(LIBUSB REQUIRED IMPORTED_TARGET libusb-1.0)
pkg_check_modules(GPIOD REQUIRED IMPORTED_TARGET libgpiod>=1.6)
pkg_check_modules(TURBOJPEG REQUIRED IMPORTED_TARGET libturbojpeg)

if(FACERIG_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
endif()
if(FACERIG_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
endif()

# ---- Helpers ------------------------------------------------------------------
# facerig_library(NAME SOURCES ... DEPS ...): one library per concern folder.
function(facerig_library name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS" ${ARGN})
  add_library(${name} STATIC ${ARG_SOURCES})
  target_include_directories(${name} PUBLIC ${CMAKE_SOURCE_DIR})
  target_link_libraries(${name} PUBLIC ${ARG_DEPS})
endfunction()

# Every test's environment. ctest -j N runs N tests at once, one core each; OpenBLAS's and OpenMP's own
# pools (CHOLMOD's supernodal factorisation) on top of that oversubscribe the cores and spin in
# sched_yield: two register_test cases side by side on 2 cores took 48.6 s with the pools, 30.3 s
# without. The product keeps the libraries' defaults.
set(FACERIG_TEST_ENVIRONMENT "OPENBLAS_NUM_THREADS=1;OMP_NUM_THREADS=1")

# facerig_test(NAME SOURCES ... DEPS ... [LABEL unit|integration] [TIMEOUT s] [COST s] [SERIAL])
# COST: the test's run time on one core of the 2-core CI machine, in seconds (ctest's COST property).
# A fresh tree has no Testing/Temporary/CTestCostData.txt, so without it ctest -j starts the tests in
# the order they are declared and a long one started last runs alone at the end. Given for the tests
# over a minute; ctest replaces it with measured times once a tree has run.
function(facerig_test name)
  cmake_parse_arguments(ARG "SERIAL" "LABEL;TIMEOUT;COST" "SOURCES;DEPS" ${ARGN})
  if(NOT FACERIG_BUILD_TESTS)
    return()
  endif()
  if(NOT ARG_LABEL)
    set(ARG_LABEL unit)
  endif()
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 120)
  endif()
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_DEPS} GTest::gtest GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE
    FACERIG_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
    FACERIG_BINARY_DIR="${CMAKE_BINARY_DIR}")
  add_test(NAME ${name} COMMAND ${name})
  set_tests_properties(${name} PROPERTIES LABELS ${ARG_LABEL} TIMEOUT ${ARG_TIMEOUT}
    ENVIRONMENT "${FACERIG_TEST_ENVIRONMENT}")
  if(ARG_SERIAL)
    set_tests_properties(${name} PROPERTIES RUN_SERIAL TRUE)
  endif()
  if(ARG_COST)
    set_tests_properties(${name} PROPERTIES COST ${ARG_COST})
  endif()
endfunction()

# facerig_benchmark(NAME SOURCES ... DEPS ...): built, never run by ctest.
function(facerig_benchmark name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS" ${ARGN})
  if(NOT FACERIG_BUILD_BENCHMARKS)
    return()
  endif()
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_DEPS} benchmark::benchmark)
endfunction()

# ---- Tree (bottom-up) ------------------------------------------------------------
add_subdirectory(common)
add_subdirectory(hw_sim)
add_subdirectory(rigd)
add_subdirectory(recon)
add_subdirectory(tests)
