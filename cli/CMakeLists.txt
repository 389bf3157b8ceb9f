# cli/: what demctl and dem-worker share about CLI11, header only: how a parse that stops early
# (--help, --version, a usage error) becomes the text to print and the exit status.
find_package(CLI11 REQUIRED)

add_library(demcli INTERFACE)
target_include_directories(demcli INTERFACE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(demcli INTERFACE CLI11::CLI11 demcore)
