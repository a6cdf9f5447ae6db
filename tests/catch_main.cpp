// The Catch2 entry point shared by every test executable. Property tests draw their cases from
// a seed that is printed (see support/core_support.h), so any failure can be replayed.
#define CATCH_CONFIG_MAIN
#include <catch2/catch.hpp>
