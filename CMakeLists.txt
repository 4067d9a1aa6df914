cmake_minimum_required(VERSION 3.18...3.31)
project(fabsim_core LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)

find_package(Python 3.10 COMPONENTS Interpreter Development.Module REQUIRED)

# nanobind ships its CMake config inside the wheel.
execute_process(COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
                OUTPUT_VARIABLE NB_DIR OUTPUT_STRIP_TRAILING_WHITESPACE)
list(APPEND CMAKE_PREFIX_PATH "${NB_DIR}")
find_package(nanobind CONFIG REQUIRED)

# Eigen comes from the cmeel-eigen wheel; CMake does not look there by itself (STACK.md).
execute_process(COMMAND "${Python_EXECUTABLE}" -m cmeel cmake
                OUTPUT_VARIABLE CMEEL_PREFIX OUTPUT_STRIP_TRAILING_WHITESPACE)
list(APPEND CMAKE_PREFIX_PATH "${CMEEL_PREFIX}")
find_package(Eigen3 3.4 CONFIG REQUIRED)

find_package(OpenMP)
# Eigen's own OpenMP (the sparse product inside CG) syncs threads thousands of
# times per solve; with another process on the cores it ran up to 60x slower
# (benchmarks). Parallelism stays in our coarse-grained loops.
add_compile_definitions(EIGEN_DONT_PARALLELIZE)

# The C++ library: every source of core/ except core/bindings (geometry,
# solvers, sheet, film, drops). It knows nothing of Python.
file(GLOB_RECURSE FABSIM_CORE_LIB_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/core/*.cpp")
list(FILTER FABSIM_CORE_LIB_SOURCES EXCLUDE REGEX "/core/bindings/")
add_library(fabsim_core_lib STATIC ${FABSIM_CORE_LIB_SOURCES})
target_include_directories(fabsim_core_lib PUBLIC "${CMAKE_CURRENT_SOURCE_DIR}/core")
target_link_libraries(fabsim_core_lib PUBLIC Eigen3::Eigen)
if(OpenMP_CXX_FOUND)
  target_link_libraries(fabsim_core_lib PUBLIC OpenMP::OpenMP_CXX)
endif()
if(NOT MSVC)
  # The code generation options nanobind_add_module gives the module's own
  # sources, so library code compiles as it did inside the module.
  target_compile_options(fabsim_core_lib PRIVATE -O3 -Wall -Wno-unused-parameter -fvisibility=hidden
                         -fno-stack-protector -ffunction-sections -fdata-sections)
endif()

# The Python module fabsim._core: the bindings (core/bindings) over the library.
file(GLOB FABSIM_BINDING_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/core/bindings/*.cpp")
nanobind_add_module(_core NB_STATIC ${FABSIM_BINDING_SOURCES})
target_link_libraries(_core PRIVATE fabsim_core_lib)
if(NOT MSVC)
  target_compile_options(_core PRIVATE -O3 -Wall -Wno-unused-parameter)
endif()

install(TARGETS _core LIBRARY DESTINATION fabsim)
