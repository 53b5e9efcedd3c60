# libFuzzer harnesses, one per reader of outside data (TREEMORPH_FUZZ=ON,
# clang only; scripts/fuzz.sh builds them in their own folder and runs them).
#
# The harnesses link one static library of the readers' own sources (and
# the few sources they call), compiled with -fsanitize=fuzzer-no-link,
# address,undefined (CMakeLists.txt): a fifth of the library sources, so the
# fuzz build takes minutes, not the whole tree's time. A reader that starts
# calling another source shows as a link error here; add that source.
set(TREEMORPH_FUZZ_READER_SOURCES
  colmap_ext/atomic_file.cc
  colmap_ext/camera_models.cc
  colmap_ext/csv_util.cc
  colmap_ext/json_util.cc
  colmap_ext/reconstruction.cc
  colmap_ext/model_io.cc           # cameras/images/points3D .bin / .txt
  colmap_ext/database.cc           # the COLMAP database
  colmap_ext/annotation_store.cc   # treemorph's tables in it
  colmap_ext/rig.cc                # rig.json
  colmap_ext/labelme.cc            # LabelMe
  colmap_ext/ground_truth.cc
  colmap_ext/row_dataset.cc        # depth and colour PNGs
  colmap_ext/pcd_io.cc             # PCD
  semantic/annotation_io.cc        # COCO, LabelMe sources
  semantic/semantic_objects.cc     # semantics.json
  morphology/ply_io.cc             # PLY
  morphology/tree_inputs.cc        # trees.json
  synth/synth_config.cc            # config.json
)
list(TRANSFORM TREEMORPH_FUZZ_READER_SOURCES PREPEND ${PROJECT_SOURCE_DIR}/)
add_library(treemorph_fuzz_readers STATIC ${TREEMORPH_FUZZ_READER_SOURCES})
target_include_directories(treemorph_fuzz_readers PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(treemorph_fuzz_readers PUBLIC Eigen3::Eigen ${OpenCV_LIBS}
                      nlohmann_json::nlohmann_json SQLite::SQLite3
                      Threads::Threads)

file(GLOB _fuzzers CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_fuzzer.cc)
set(TREEMORPH_FUZZERS)
foreach(f ${_fuzzers})
  get_filename_component(_name ${f} NAME_WE)
  add_executable(${_name} ${f})
  target_link_libraries(${_name} PRIVATE treemorph_fuzz_readers)
  target_compile_options(${_name} PRIVATE ${TREEMORPH_WARNINGS}
                         -fsanitize=fuzzer)
  target_link_options(${_name} PRIVATE -fsanitize=fuzzer)
  set_target_properties(${_name} PROPERTIES
                        RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/fuzz)
  list(APPEND TREEMORPH_FUZZERS ${_name})
endforeach()
add_custom_target(fuzzers DEPENDS ${TREEMORPH_FUZZERS})
