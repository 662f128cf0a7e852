cmake_minimum_required(VERSION 3.18)
# C is enabled because PCL's CMake config (via VTK) looks for MPI's C target.
project(shelfpick VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(SHELFPICK_BUILD_TESTS "Build the GoogleTest suite" ON)
option(SHELFPICK_BUILD_BENCH "Build the benchmarks" ON)
# `import shelfpick` (pybind11). Its static libraries must be position-independent to go into
# the module. Not with the sanitizers: the ASan runtime cannot be loaded into a Python process.
option(SHELFPICK_BUILD_PYTHON "Build the Python module (build/python/shelfpick*.so)" ON)

find_package(Threads REQUIRED)
find_package(PkgConfig REQUIRED)
find_package(mujoco REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(spdlog REQUIRED)
find_package(Torch REQUIRED)
find_package(PCL 1.10 REQUIRED COMPONENTS common io features search kdtree segmentation)

add_compile_options(-Wall -Wextra)

# AddressSanitizer + UndefinedBehaviorSanitizer build (.ci/run builds one in build-asan).
# Third-party libraries (LibTorch, MuJoCo, PCL, OpenCV) are Debian's uninstrumented builds:
# ASan still sees their heap through its malloc, but reports only what our code does wrong.
option(SHELFPICK_SANITIZE "Build with -fsanitize=address,undefined" OFF)
if(SHELFPICK_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer
                      -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

if(SHELFPICK_SANITIZE)
  set(SHELFPICK_BUILD_PYTHON OFF)
endif()
if(SHELFPICK_BUILD_PYTHON)
  # Debian's interpreter: the one python3-dev, python3-numpy and python3-pytest are for (a
  # pyenv or conda python3 earlier on PATH would be found first otherwise).
  if(NOT DEFINED Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
    set(Python3_EXECUTABLE /usr/bin/python3)
  endif()
  find_package(Python3 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
  set(PYBIND11_FINDPYTHON ON)
  find_package(pybind11 2.6 CONFIG REQUIRED)
  set(CMAKE_POSITION_INDEPENDENT_CODE ON)
endif()

add_library(shelfpick_core STATIC
  src/common/atomic_file.cpp
  src/common/file_lock.cpp
  src/common/json_util.cpp
  src/scene/object_set.cpp
  src/scene/scene.cpp
  src/scene/spawn.cpp
  src/scene/mjcf.cpp
  src/scene/box_geometry.cpp
  src/sim/model.cpp
  src/sim/world.cpp
  src/sim/access.cpp
  src/sim/pile.cpp
  src/camera/camera.cpp
  src/camera/noise.cpp
  src/camera/sensor.cpp
  src/camera/reproject.cpp
  src/dataset/config.cpp
  src/dataset/labels.cpp
  src/dataset/records.cpp
  src/dataset/shard.cpp
  src/dataset/generator.cpp
  src/dataset/writer.cpp
  src/dataset/segdata.cpp
  src/dataset/reader.cpp
  src/dataset/merge.cpp
  src/dataset/store.cpp
  src/dataset/export.cpp
)
target_include_directories(shelfpick_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(shelfpick_core PUBLIC
  mujoco::mujoco ${OpenCV_LIBS} nlohmann_json::nlohmann_json spdlog::spdlog Threads::Threads)
target_include_directories(shelfpick_core SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
target_compile_definitions(shelfpick_core PUBLIC
  SHELFPICK_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}")

# The network and its training: the only code that includes LibTorch (slow to compile).
add_library(shelfpick_ml STATIC
  src/model/net.cpp
  src/model/inference.cpp
  src/model/model_file.cpp
  src/model/input.cpp
  src/model/precision.cpp
  src/model/segnet.cpp
  src/train/segtrain.cpp
  src/train/metrics.cpp
  src/train/data.cpp
  src/train/plot.cpp
  src/train/trainer.cpp
  src/train/evaluate.cpp
)
find_package(ZLIB REQUIRED)  # model file checksums (crc32)
target_link_libraries(shelfpick_ml PUBLIC shelfpick_core ${TORCH_LIBRARIES} ZLIB::ZLIB)
target_include_directories(shelfpick_ml SYSTEM PUBLIC ${TORCH_INCLUDE_DIRS})

# Perception (PCL) and the planner.
add_library(shelfpick_plan STATIC
  src/perception/segmenter.cpp
  src/perception/depth.cpp
  src/perception/crop.cpp
  src/perception/faces.cpp
  src/perception/joins.cpp
  src/perception/recovery.cpp
  src/perception/resolution.cpp
  src/perception/shelf_frame.cpp
  src/perception/sizes.cpp
  src/perception/bands.cpp
  src/perception/boundaries.cpp
  src/perception/seams.cpp
  src/perception/segment_count.cpp
  src/perception/lccp.cpp
  src/perception/cloud_header.cpp
  src/perception/input.cpp
  src/perception/box_estimate.cpp
  src/perception/scene_fit.cpp
  src/perception/learned.cpp
  src/planner/selection.cpp
  src/planner/feasibility.cpp
  src/planner/planner.cpp
  src/planner/plan_config.cpp
  src/planner/report.cpp
  src/planner/warm.cpp
  src/planner/sequence.cpp
  src/planner/verify.cpp
  src/planner/picture.cpp
  src/trial/trial.cpp
  src/trial/sequence.cpp
  src/trial/feasibility_audit.cpp
  src/trial/decisions.cpp
  src/trial/runner.cpp
)
target_link_libraries(shelfpick_plan PUBLIC shelfpick_ml ${PCL_LIBRARIES})
target_include_directories(shelfpick_plan SYSTEM PUBLIC ${PCL_INCLUDE_DIRS})
target_compile_definitions(shelfpick_plan PUBLIC ${PCL_DEFINITIONS})

# The planning service (cpp-httplib, Debian's split build: header + libcpp-httplib.so).
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
pkg_check_modules(LIBZIP REQUIRED IMPORTED_TARGET libzip)  # serve: a kept plan as a zip
add_library(shelfpick_service STATIC src/service/service.cpp src/service/page.cpp
                                     src/service/history.cpp)
target_link_libraries(shelfpick_service PUBLIC shelfpick_plan PkgConfig::HTTPLIB Threads::Threads
                                               PkgConfig::LIBZIP)

add_executable(shelfpick
  src/cli/main.cpp
  src/cli/cmd_scene.cpp
  src/cli/cmd_simulate.cpp
  src/cli/cmd_render.cpp
  src/cli/cmd_generate.cpp
  src/cli/cmd_merge.cpp
  src/cli/cmd_pack.cpp
  src/cli/cmd_export.cpp
  src/cli/cmd_train.cpp
  src/cli/cmd_evaluate.cpp
  src/cli/cmd_plan.cpp
  src/cli/cmd_calibrate.cpp
  src/cli/cmd_demo.cpp
  src/cli/cmd_trial.cpp
  src/cli/cmd_serve.cpp
)
target_link_libraries(shelfpick PRIVATE shelfpick_service CLI11::CLI11)
# The shipped model, used when --model is not given.
target_compile_definitions(shelfpick PRIVATE
  SHELFPICK_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}"
  SHELFPICK_DEFAULT_MODEL="${CMAKE_CURRENT_SOURCE_DIR}/models/default/best.model")

if(SHELFPICK_BUILD_PYTHON)
  pybind11_add_module(shelfpick_python MODULE src/python/module.cpp)
  set_target_properties(shelfpick_python PROPERTIES OUTPUT_NAME shelfpick
                        LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/python)
  target_link_libraries(shelfpick_python PRIVATE shelfpick_plan)
  target_compile_definitions(shelfpick_python PRIVATE
    SHELFPICK_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}"
    SHELFPICK_DEFAULT_MODEL="${CMAKE_CURRENT_SOURCE_DIR}/models/default/best.model")
endif()

if(SHELFPICK_BUILD_BENCH)
  add_executable(shelfpick_bench_generate bench/bench_generate.cpp)
  target_link_libraries(shelfpick_bench_generate PRIVATE shelfpick_core)
  add_executable(shelfpick_bench_labels bench/bench_labels.cpp)
  target_link_libraries(shelfpick_bench_labels PRIVATE shelfpick_core)
  add_executable(shelfpick_bench_read bench/bench_read.cpp)
  target_link_libraries(shelfpick_bench_read PRIVATE shelfpick_core)
  add_executable(shelfpick_bench_model bench/bench_model.cpp)
  target_link_libraries(shelfpick_bench_model PRIVATE shelfpick_ml)
  add_executable(shelfpick_bench_serve bench/bench_serve.cpp)
  target_link_libraries(shelfpick_bench_serve PRIVATE shelfpick_service)
  target_compile_definitions(shelfpick_bench_serve PRIVATE
    SHELFPICK_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}"
    SHELFPICK_DEFAULT_MODEL="${CMAKE_CURRENT_SOURCE_DIR}/models/default/best.model")
  add_executable(shelfpick_bench_feasibility bench/bench_feasibility.cpp)
  target_link_libraries(shelfpick_bench_feasibility PRIVATE shelfpick_plan)
  add_executable(shelfpick_bench_decisions bench/bench_decisions.cpp)
  target_link_libraries(shelfpick_bench_decisions PRIVATE shelfpick_plan)
  add_executable(shelfpick_bench_verify bench/bench_verify.cpp)
  target_link_libraries(shelfpick_bench_verify PRIVATE shelfpick_plan)
  target_compile_definitions(shelfpick_bench_verify PRIVATE
    SHELFPICK_DEFAULT_MODEL="${CMAKE_CURRENT_SOURCE_DIR}/models/default/best.model")
  add_executable(shelfpick_bench_picture bench/bench_picture.cpp)
  target_link_libraries(shelfpick_bench_picture PRIVATE shelfpick_plan)
  target_compile_definitions(shelfpick_bench_picture PRIVATE
    SHELFPICK_DEFAULT_MODEL="${CMAKE_CURRENT_SOURCE_DIR}/models/default/best.model")
  add_executable(shelfpick_bench_segment bench/bench_segment.cpp tests/real_photo.cpp)
  target_link_libraries(shelfpick_bench_segment PRIVATE shelfpick_plan)
  add_executable(shelfpick_bench_estimate bench/bench_estimate.cpp)
  target_link_libraries(shelfpick_bench_estimate PRIVATE shelfpick_plan)
  add_executable(shelfpick_bench_plan bench/bench_plan.cpp tests/real_photo.cpp)
  target_link_libraries(shelfpick_bench_plan PRIVATE shelfpick_plan)
  target_compile_definitions(shelfpick_bench_plan PRIVATE
    SHELFPICK_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}"
    SHELFPICK_DEFAULT_MODEL="${CMAKE_CURRENT_SOURCE_DIR}/models/default/best.model")
endif()

if(SHELFPICK_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
  # The physics tests link only the core library, so they build without LibTorch and PCL.
  add_executable(shelfpick_physics_tests tests/test_physics.cpp tests/test_mujoco_log.cpp)
  target_link_libraries(shelfpick_physics_tests PRIVATE shelfpick_core GTest::gtest_main)
  gtest_discover_tests(shelfpick_physics_tests DISCOVERY_TIMEOUT 60)
  add_executable(shelfpick_tests
    tests/test_scene.cpp
    tests/test_camera.cpp
    tests/test_dataset.cpp
    tests/test_bad_input.cpp
    tests/test_model.cpp
    tests/test_bad_input_model.cpp
    tests/test_hostile.cpp
    tests/test_fuzz.cpp
    tests/test_interrupt.cpp
    tests/test_pack.cpp
    tests/test_perception.cpp
    tests/test_planner.cpp
    tests/test_plan.cpp
    tests/real_photo.cpp
    tests/test_real_photos.cpp
    tests/test_real_set.cpp
    tests/test_reproject.cpp
    tests/test_scoring_view.cpp
    tests/test_sequence.cpp
    tests/test_picture.cpp
    tests/test_sensor.cpp
    tests/test_segdata.cpp
    tests/test_learned.cpp
    tests/test_service.cpp
    tests/test_trial.cpp
    tests/test_util.cpp
  )
  target_link_libraries(shelfpick_tests PRIVATE shelfpick_service GTest::gtest_main)
  target_compile_definitions(shelfpick_tests PRIVATE
    SHELFPICK_BINARY="$<TARGET_FILE:shelfpick>")
  add_dependencies(shelfpick_tests shelfpick)
  gtest_discover_tests(shelfpick_tests DISCOVERY_TIMEOUT 60)
  # generate --shard auto on a real one-node SLURM (slurm-wlm, munge) started by the test.
  add_test(NAME SlurmLocal.ArrayAndMergeEqualTheSingleProcessRun
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/tests/slurm_local.sh $<TARGET_FILE:shelfpick>)
  set_tests_properties(SlurmLocal.ArrayAndMergeEqualTheSingleProcessRun PROPERTIES TIMEOUT 600
                       SKIP_RETURN_CODE 77)
  if(SHELFPICK_BUILD_PYTHON)
    # The bindings' tests (tests/python), run by Debian's pytest on the module just built.
    add_test(NAME Python.Bindings
             COMMAND ${Python3_EXECUTABLE} -m pytest -q -p no:cacheprovider
                     ${CMAKE_CURRENT_SOURCE_DIR}/tests/python)
    set_tests_properties(Python.Bindings PROPERTIES TIMEOUT 900
      ENVIRONMENT "PYTHONPATH=${CMAKE_BINARY_DIR}/python;SHELFPICK_BINARY=$<TARGET_FILE:shelfpick>")
    # Every command of the README and docs/ run (scaled down where the docs say so).
    add_test(NAME Docs.EveryCommandRuns
             COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/scripts/check_docs.py
                     --build ${CMAKE_BINARY_DIR})
    # COST: started first (ctest -j runs the costliest first), not alone at the end.
    set_tests_properties(Docs.EveryCommandRuns PROPERTIES TIMEOUT 2400 COST 10000)
  endif()
endif()
