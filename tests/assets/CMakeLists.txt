# The committed meshes and objects.json must be exactly what assets/tools/generate_meshes.py writes.
find_package(Python3 REQUIRED COMPONENTS Interpreter)
add_test(NAME assets_match_their_generator
  COMMAND Python3::Interpreter "${CMAKE_CURRENT_SOURCE_DIR}/check_regenerate.py" "${SPACEVLA_ASSETS_DIR}")
set_tests_properties(assets_match_their_generator PROPERTIES TIMEOUT 120 PASS_REGULAR_EXPRESSION "^PASS")
set_tests_properties(assets_match_their_generator PROPERTIES LABELS unit)
