# The C# binding test runs Mono against the shipped libdynem.so: the C side links that same
# shared library (not the static twin), so both sides light from one copy of the code, and
# DllImport("dynem") finds it through LD_LIBRARY_PATH = the directory of DYNEM_LIBRARY_FILE.
set_property(TARGET test_csharp_binding PROPERTY LINK_LIBRARIES dynem_testsupport dynem PkgConfig::CMOCKA m)
target_compile_definitions(test_csharp_binding PRIVATE DYNEM_LIBRARY_FILE="$<TARGET_FILE:dynem>")
add_dependencies(test_csharp_binding dynem)
