// A shared object that is not a cvgnn plugin: it defines no entry point.
extern "C" int not_a_cvgnn_plugin() {
  return 1;
}
