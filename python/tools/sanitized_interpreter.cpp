// The Python interpreter as a program of the sanitized build (`make test-tsan`): Debian's
// /usr/bin/python3 is not position-independent, and ThreadSanitizer's runtime cannot run inside
// it, so the threaded Python tests run in this PIE build of the same interpreter (libpython, the
// same standard library and site-packages), with the TSan runtime linked in.
#include <Python.h>

int main(int argc, char** argv) {
  return Py_BytesMain(argc, argv);
}
