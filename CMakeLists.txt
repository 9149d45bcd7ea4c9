cmake_minimum_required(VERSION 3.20)
project(turb VERSION 0.3.0 LANGUAGES C CXX)
# The one version source: turb_version.h (C), turb.pc, turbConfigVersion.cmake and,
# through pyproject.toml's regex, the Python package all read it from here.

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

option(TURB_BUILD_TESTS "Build the C tests" ON)
option(TURB_BUILD_BENCH "Build the C benchmarks" ON)
option(TURB_BUILD_PYTHON "Build the pybind11 module" OFF)
option(TURB_BUILD_FUZZ "Build the libFuzzer target (needs clang; scripts/fuzz.sh)" OFF)
# FFTW is GPL-2+: a libturb built with it is GPL; without it MIT (clFFT only).
option(TURB_WITH_FFTW "Host FFT backend for CPU devices through FFTW 3 (GPL; Debian libfftw3-dev)" OFF)
if(SKBUILD)
  set(TURB_BUILD_PYTHON ON)
  set(TURB_BUILD_TESTS OFF)
  set(TURB_BUILD_BENCH OFF)
endif()

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release)
endif()
set(CMAKE_C_STANDARD 11)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)

# Sanitizer build type: cmake -DCMAKE_BUILD_TYPE=Asan
set(CMAKE_C_FLAGS_ASAN "-O1 -g -fsanitize=address,undefined -fno-omit-frame-pointer" CACHE STRING "")
set(CMAKE_CXX_FLAGS_ASAN "${CMAKE_C_FLAGS_ASAN}" CACHE STRING "")
set(CMAKE_SHARED_LINKER_FLAGS_ASAN "-fsanitize=address,undefined" CACHE STRING "")
set(CMAKE_EXE_LINKER_FLAGS_ASAN "-fsanitize=address,undefined" CACHE STRING "")

find_package(OpenCL REQUIRED)
find_package(Threads REQUIRED)
find_library(CLFFT_LIBRARY NAMES clFFT REQUIRED)
find_path(CLFFT_INCLUDE_DIR clFFT.h REQUIRED)
# OpenEXR >= 3.1 for its C API (OpenEXRCore, <openexr.h>); Debian: libopenexr-dev.
find_package(PkgConfig REQUIRED)
pkg_check_modules(OPENEXR REQUIRED IMPORTED_TARGET OpenEXR>=3.1)
if(TURB_WITH_FFTW)
  pkg_check_modules(FFTW REQUIRED IMPORTED_TARGET fftw3f fftw3)
  find_library(FFTWF_THREADS_LIBRARY NAMES fftw3f_threads REQUIRED)
  find_library(FFTW_THREADS_LIBRARY NAMES fftw3_threads REQUIRED)
  set(TURB_FFTW_LIBS ${FFTWF_THREADS_LIBRARY} ${FFTW_THREADS_LIBRARY} PkgConfig::FFTW)
endif()

# ---- kernels/*.cl embedded into the library --------------------------------
file(GLOB TURB_KERNEL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/kernels/*.cl)
set(TURB_EMBEDDED ${CMAKE_CURRENT_BINARY_DIR}/kernels_embedded.c)
add_custom_command(
  OUTPUT ${TURB_EMBEDDED}
  COMMAND ${CMAKE_COMMAND} "-DOUT=${TURB_EMBEDDED}" "-DSOURCES=${TURB_KERNEL_SOURCES}"
          -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/embed_kernels.cmake
  DEPENDS ${TURB_KERNEL_SOURCES} ${CMAKE_CURRENT_SOURCE_DIR}/cmake/embed_kernels.cmake
  COMMENT "Embedding OpenCL kernels"
  VERBATIM)

# ---- the C library -------------------------------------------------------
configure_file(cmake/turb_version.h.in ${CMAKE_CURRENT_BINARY_DIR}/include/turb_version.h @ONLY)
file(GLOB TURB_C_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/libturb/src/*/*.c)
if(NOT TURB_WITH_FFTW)
  list(FILTER TURB_C_SOURCES EXCLUDE REGEX "/fft_fftw[^/]*\\.c$")
endif()
# The sources are compiled once (turb_objects): the shared library and the tests and benchmarks
# that need its hidden internals (tests/c/internal, bench_fft, bench_dct) link the same objects.
add_library(turb_objects OBJECT ${TURB_C_SOURCES} ${TURB_EMBEDDED})
target_include_directories(turb_objects
  PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/libturb/include ${CMAKE_CURRENT_BINARY_DIR}/include
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/libturb/src ${CLFFT_INCLUDE_DIR})
target_compile_definitions(turb_objects PRIVATE CL_TARGET_OPENCL_VERSION=120 TURB_BUILDING_LIBRARY=1)
target_compile_options(turb_objects PRIVATE -Wall -Wextra -Wno-unused-parameter -fvisibility=hidden)
# `#pragma omp simd` (vectorised max reductions in the exact error measurement); no OpenMP runtime
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/libturb/src/synthesis/two_scale_error.c PROPERTIES COMPILE_OPTIONS -fopenmp-simd)
target_link_libraries(turb_objects PRIVATE OpenCL::OpenCL PkgConfig::OPENEXR Threads::Threads ${TURB_FFTW_LIBS})
if(TURB_WITH_FFTW)
  target_compile_definitions(turb_objects PRIVATE TURB_WITH_FFTW=1)
endif()
add_library(turb SHARED $<TARGET_OBJECTS:turb_objects>)
target_include_directories(turb
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/libturb/include> $<BUILD_INTERFACE:${CMAKE_CURRENT_BINARY_DIR}/include>
         $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(turb PRIVATE OpenCL::OpenCL ${CLFFT_LIBRARY} PkgConfig::OPENEXR Threads::Threads m ${TURB_FFTW_LIBS})
# SOVERSION: the ABI. Before 1.0 every minor release may grow public structs
# (turb_opts, turb_plan_info), so the soname carries major.minor (libturb.so.0.3);
# from 1.0 on, the major version alone.
if(PROJECT_VERSION_MAJOR EQUAL 0)
  set(TURB_SOVERSION ${PROJECT_VERSION_MAJOR}.${PROJECT_VERSION_MINOR})
else()
  set(TURB_SOVERSION ${PROJECT_VERSION_MAJOR})
endif()
set_target_properties(turb PROPERTIES VERSION ${PROJECT_VERSION} SOVERSION ${TURB_SOVERSION})

# ---- tests and benchmarks --------------------------------------------------
if(TURB_BUILD_TESTS)
  enable_testing()
  file(GLOB TURB_C_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/tests/c/test_*.c)
  foreach(src IN LISTS TURB_C_TESTS)
    get_filename_component(name ${src} NAME_WE)
    add_executable(${name} ${src})
    target_link_libraries(${name} PRIVATE turb)
    target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/libturb/src)
    target_compile_definitions(${name} PRIVATE "TURB_SOURCE_DIR=\"${CMAKE_CURRENT_SOURCE_DIR}\"")
    target_link_libraries(${name} PRIVATE OpenCL::OpenCL Threads::Threads m)
    add_test(NAME ${name} COMMAND ${name})
    set_tests_properties(${name} PROPERTIES TIMEOUT 600)
  endforeach()
  # Internal helpers (hidden in libturb.so): tests built from the library's sources.
  file(GLOB TURB_C_INTERNAL_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/tests/c/internal/test_*.c)
  foreach(src IN LISTS TURB_C_INTERNAL_TESTS)
    get_filename_component(name ${src} NAME_WE)
    add_executable(${name} ${src} $<TARGET_OBJECTS:turb_objects>)
    target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/libturb/include ${CMAKE_CURRENT_BINARY_DIR}/include
                               ${CMAKE_CURRENT_SOURCE_DIR}/libturb/src ${CLFFT_INCLUDE_DIR})
    target_compile_definitions(${name} PRIVATE CL_TARGET_OPENCL_VERSION=120 $<$<BOOL:${TURB_WITH_FFTW}>:TURB_WITH_FFTW=1>)
    target_link_libraries(${name} PRIVATE OpenCL::OpenCL ${CLFFT_LIBRARY} PkgConfig::OPENEXR Threads::Threads m
                          ${TURB_FFTW_LIBS})
    add_test(NAME ${name} COMMAND ${name})
    set_tests_properties(${name} PROPERTIES TIMEOUT 600)
  endforeach()
  if(TURB_WITH_FFTW)
    # FFTW serves the CPU device; the clFFT error paths still need their run
    add_test(NAME test_failures_clfft COMMAND test_failures)
    set_tests_properties(test_failures_clfft PROPERTIES TIMEOUT 600 ENVIRONMENT TURB_FFT=clfft COST 100)
  endif()
  # ctest -j starts the longest first (seconds on 2 cores; ctest refines them from its own runs)
  set_tests_properties(test_failures PROPERTIES COST 45)
  set_tests_properties(test_soak PROPERTIES COST 13)
endif()
if(TURB_BUILD_BENCH)
  file(GLOB TURB_C_BENCH CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench/bench_*.c)
  foreach(src IN LISTS TURB_C_BENCH)
    get_filename_component(name ${src} NAME_WE)
    if(name STREQUAL "bench_dct" AND NOT TURB_WITH_FFTW)
      continue()  # the FFTW backend's DCT passes
    endif()
    if(name STREQUAL "bench_fft" OR name STREQUAL "bench_dct")
      # times the internal FFT layer: the library's sources built in
      add_executable(${name} ${src} $<TARGET_OBJECTS:turb_objects>)
      target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/libturb/include ${CMAKE_CURRENT_BINARY_DIR}/include)
      target_link_libraries(${name} PRIVATE PkgConfig::OPENEXR Threads::Threads ${TURB_FFTW_LIBS})
    else()
      add_executable(${name} ${src})
      target_link_libraries(${name} PRIVATE turb)
    endif()
    target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/libturb/src ${CLFFT_INCLUDE_DIR})
    target_compile_definitions(${name} PRIVATE CL_TARGET_OPENCL_VERSION=120)
    target_link_libraries(${name} PRIVATE OpenCL::OpenCL ${CLFFT_LIBRARY} m)
  endforeach()
  # bench_fft times the host libraries directly too: FFTW (as the backend plans
  # it) and KissFFT (BSD-3, Debian libkissfft-dev; evaluated, not a backend).
  pkg_check_modules(KISSFFT QUIET IMPORTED_TARGET kissfft-float)
  if(TURB_WITH_FFTW)
    target_compile_definitions(bench_fft PRIVATE TURB_WITH_FFTW=1)
    target_link_libraries(bench_fft PRIVATE ${TURB_FFTW_LIBS})
    target_compile_definitions(bench_dct PRIVATE TURB_WITH_FFTW=1)
  endif()
  if(KISSFFT_FOUND)
    target_compile_definitions(bench_fft PRIVATE TURB_WITH_KISSFFT=1)
    target_link_libraries(bench_fft PRIVATE PkgConfig::KISSFFT)
  endif()
endif()

if(TURB_BUILD_FUZZ)
  # The library's sources compiled into the target, instrumented for coverage.
  set(TURB_FUZZ_FLAGS -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined -g)
  add_executable(fuzz_plan ${CMAKE_CURRENT_SOURCE_DIR}/tests/fuzz/fuzz_plan.c ${TURB_C_SOURCES} ${TURB_EMBEDDED})
  target_include_directories(fuzz_plan PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/libturb/include ${CMAKE_CURRENT_BINARY_DIR}/include
                             ${CMAKE_CURRENT_SOURCE_DIR}/libturb/src ${CLFFT_INCLUDE_DIR})
  target_compile_definitions(fuzz_plan PRIVATE CL_TARGET_OPENCL_VERSION=120)
  target_compile_options(fuzz_plan PRIVATE ${TURB_FUZZ_FLAGS})
  target_link_options(fuzz_plan PRIVATE ${TURB_FUZZ_FLAGS})
  target_link_libraries(fuzz_plan PRIVATE OpenCL::OpenCL ${CLFFT_LIBRARY} PkgConfig::OPENEXR Threads::Threads m ${TURB_FFTW_LIBS})
  if(TURB_WITH_FFTW)
    target_compile_definitions(fuzz_plan PRIVATE TURB_WITH_FFTW=1)
  endif()
endif()

# ---- Python module (pip install . through scikit-build-core) ---------------
if(TURB_BUILD_PYTHON)
  find_package(Python COMPONENTS Interpreter Development.Module REQUIRED)
  find_package(pybind11 CONFIG REQUIRED)
  pybind11_add_module(_turb python/src/module.cpp)
  target_link_libraries(_turb PRIVATE turb)
  target_include_directories(_turb PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/libturb/src) # param_names.h
  set_target_properties(_turb PROPERTIES INSTALL_RPATH "$ORIGIN")
  install(TARGETS _turb LIBRARY DESTINATION turb COMPONENT python)
  install(TARGETS turb LIBRARY DESTINATION turb NAMELINK_SKIP COMPONENT python)
endif()

# ---- install: library, header, CMake package config, pkg-config ------------
if(NOT SKBUILD)
  install(TARGETS turb EXPORT turbTargets
    LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
    ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
    RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
  install(FILES libturb/include/turb.h ${CMAKE_CURRENT_BINARY_DIR}/include/turb_version.h DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
  install(EXPORT turbTargets NAMESPACE turb:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/turb)
  configure_package_config_file(cmake/turbConfig.cmake.in ${CMAKE_CURRENT_BINARY_DIR}/turbConfig.cmake
    INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/turb)
  write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/turbConfigVersion.cmake
    COMPATIBILITY SameMajorVersion)
  install(FILES ${CMAKE_CURRENT_BINARY_DIR}/turbConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/turbConfigVersion.cmake
    DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/turb)
  configure_file(cmake/turb.pc.in ${CMAKE_CURRENT_BINARY_DIR}/turb.pc @ONLY)
  install(FILES ${CMAKE_CURRENT_BINARY_DIR}/turb.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)
endif()
