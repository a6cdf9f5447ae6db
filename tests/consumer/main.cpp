// Uses only installed headers: a complex product and its gradient.
#include <cvgnn/core/core.h>

#include <cstdio>

int main() {
  using namespace cvgnn::core;
  Variable<cdouble> z(Tensor<cdouble>::full({2}, cdouble(3, 4)), true);
  sum(abs2(z)).backward();  // grad of |z|^2 is 2z
  const bool ok = z.grad()[0] == cdouble(6, 8);
  std::printf("consumer: grad = (%g, %g) %s\n", z.grad()[0].real(), z.grad()[0].imag(),
              ok ? "ok" : "WRONG");
  return ok ? 0 : 1;
}
