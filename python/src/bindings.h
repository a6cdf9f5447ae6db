// Shared pieces of the Python bindings: NumPy <-> Tensor conversion, the Python-side Variable
// (one class for the four element types) and the per-part binding entry points.
//
// Conversions: NumPy -> cvgnn copies once (a Tensor owns its storage, a std::vector with the
// library's caching allocator, so it cannot adopt NumPy's memory); cvgnn -> NumPy never copies:
// a returned array owns the moved-out Tensor through a capsule, and Variable.value / .grad are
// views of the node's tensors kept alive by the Variable.
#pragma once

#include <pybind11/complex.h>
#include <pybind11/functional.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <complex>
#include <cstring>
#include <exception>
#include <memory>
#include <string>
#include <variant>
#include <vector>

#include <cvgnn/core/dtype.h>
#include <cvgnn/core/error.h>
#include <cvgnn/core/random.h>
#include <cvgnn/core/tensor.h>
#include <cvgnn/core/variable.h>

namespace cvgnn::python {

namespace py = pybind11;
using core::cdouble;
using core::cfloat;

void bind_core(py::module_& m);
void bind_graph(py::module_& m);
void bind_nn(py::module_& m);
void bind_toolkit(py::module_& m);
void bind_sim(py::module_& m);
void bind_tasks(py::module_& m);
void bind_plugin(py::module_& m);
void bind_ops(py::module_& m);              // after bind_core and bind_graph
void bind_message_passing(py::module_& m);  // after bind_nn

// ---- dtypes ------------------------------------------------------------------------------------

template <class T>
std::string dtype_string() {
  return std::string(core::dtype_name<T>());
}

inline std::string dtype_string_of(const py::array& a) {
  return py::str(a.dtype()).cast<std::string>();
}

// `obj` as a NumPy array: arrays pass through, anything else goes through numpy.asarray (with
// `dtype` when given, so Python lists of numbers convert).
inline py::array as_array(py::handle obj, py::object dtype = py::none()) {
  if (py::isinstance<py::array>(obj)) return py::reinterpret_borrow<py::array>(obj);
  py::module_ np = py::module_::import("numpy");
  try {
    return np.attr("asarray")(obj, dtype).cast<py::array>();
  } catch (py::error_already_set& e) {
    throw py::type_error("cannot convert " + py::repr(obj).cast<std::string>() +
                         " to a NumPy array: " + e.what());
  }
}

inline void require_contiguous(const py::array& a, const std::string& what) {
  if (!(a.flags() & py::array::c_style))
    throw py::value_error(what +
                          " must be a C-contiguous array (use numpy.ascontiguousarray); got "
                          "strides " +
                          py::str(a.attr("strides")).cast<std::string>());
}

inline std::string shape_string(const py::array& a) {
  std::string s = "(";
  for (py::ssize_t k = 0; k < a.ndim(); ++k) s += (k ? ", " : "") + std::to_string(a.shape(k));
  return s + (a.ndim() == 1 ? ",)" : ")");
}

// Checks rank and extents: -1 in `dims` accepts any extent.
inline void require_shape(const py::array& a, const std::string& what,
                          const std::vector<int64_t>& dims) {
  bool ok = a.ndim() == static_cast<py::ssize_t>(dims.size());
  for (std::size_t k = 0; ok && k < dims.size(); ++k) ok = dims[k] < 0 || a.shape(k) == dims[k];
  if (!ok) {
    std::string want = "(";
    for (std::size_t k = 0; k < dims.size(); ++k)
      want += (k ? ", " : "") + (dims[k] < 0 ? std::string("n") : std::to_string(dims[k]));
    want += dims.size() == 1 ? ",)" : ")";
    throw py::value_error(what + " must have shape " + want + ", got " + shape_string(a));
  }
}

// A NumPy array (or anything numpy.asarray converts) as a Tensor<T>: the dtype must be T's
// (TypeError otherwise), the array C-contiguous (ValueError) and, when `dims` is given, of that
// shape (ValueError). One copy.
template <class T>
core::Tensor<T> to_tensor(py::handle obj, const std::string& what,
                          const std::vector<int64_t>* dims = nullptr) {
  py::array a = py::isinstance<py::array>(obj) ? py::reinterpret_borrow<py::array>(obj)
                                               : as_array(obj, py::dtype::of<T>());
  if (!py::isinstance<py::array_t<T>>(a))
    throw py::type_error(what + " must have dtype " + dtype_string<T>() + ", got " +
                         dtype_string_of(a));
  require_contiguous(a, what);
  if (dims) require_shape(a, what, *dims);
  if (a.ndim() > core::kMaxRank)
    throw py::value_error(what + " has " + std::to_string(a.ndim()) +
                          " axes; cvgnn tensors have at most " + std::to_string(core::kMaxRank));
  std::vector<int64_t> extents(a.shape(), a.shape() + a.ndim());
  auto t = core::Tensor<T>::uninitialized(core::Shape(extents));
  if (t.numel() > 0) std::memcpy(t.data(), a.data(), sizeof(T) * static_cast<size_t>(t.numel()));
  return t;
}
template <class T>
core::Tensor<T> to_tensor(py::handle obj, const std::string& what, std::vector<int64_t> dims) {
  return to_tensor<T>(obj, what, &dims);
}

// A 1-D array of T as a std::vector (one copy).
template <class T>
std::vector<T> to_vector(py::handle obj, const std::string& what, int64_t length = -1) {
  core::Tensor<T> t = to_tensor<T>(obj, what, std::vector<int64_t>{length});
  return t.to_vector();
}

// A 1-D array of integers (any integer dtype) as int64 values; floats are a TypeError.
inline std::vector<int64_t> to_index(py::handle obj, const std::string& what, int64_t length = -1) {
  py::array a = as_array(obj);
  if (a.size() == 0 && a.ndim() == 1) return {};
  const char kind = a.dtype().kind();
  if (kind != 'i' && kind != 'u')
    throw py::type_error(what + " must hold integers, got dtype " + dtype_string_of(a));
  require_shape(a, what, {length});
  py::array_t<int64_t, py::array::c_style | py::array::forcecast> b(a);
  return std::vector<int64_t>(b.data(), b.data() + b.size());
}

// ---- cvgnn -> NumPy ----------------------------------------------------------------------------

inline std::vector<py::ssize_t> strides_of(const core::Shape& shape, std::size_t item) {
  std::vector<py::ssize_t> strides(shape.rank());
  py::ssize_t s = static_cast<py::ssize_t>(item);
  for (int k = shape.rank() - 1; k >= 0; --k) {
    strides[k] = s;
    s *= shape[k];
  }
  return strides;
}
inline std::vector<py::ssize_t> extents_of(const core::Shape& shape) {
  std::vector<int64_t> v = shape.to_vector();
  return {v.begin(), v.end()};
}

// The tensor moved into a NumPy array that owns it (no copy of the elements).
template <class T>
py::array_t<T> to_numpy(core::Tensor<T>&& t) {
  auto* owner = new core::Tensor<T>(std::move(t));
  py::capsule capsule(owner, [](void* p) { delete static_cast<core::Tensor<T>*>(p); });
  return py::array_t<T>(extents_of(owner->shape()), strides_of(owner->shape(), sizeof(T)),
                        owner->data(), capsule);
}

// A NumPy view of `t`, which `owner` (a Python object) keeps alive.
template <class T>
py::array_t<T> view_numpy(const core::Tensor<T>& t, py::handle owner, bool writeable = true) {
  py::array_t<T> a(extents_of(t.shape()), strides_of(t.shape(), sizeof(T)), t.data(), owner);
  if (!writeable) a.attr("setflags")(py::arg("write") = false);
  return a;
}

// A vector moved into a NumPy array that owns it.
template <class T>
py::array_t<T> vector_to_numpy(std::vector<T>&& v) {
  auto* owner = new std::vector<T>(std::move(v));
  py::capsule capsule(owner, [](void* p) { delete static_cast<std::vector<T>*>(p); });
  return py::array_t<T>({static_cast<py::ssize_t>(owner->size())}, {sizeof(T)}, owner->data(),
                        capsule);
}
// A read-only view of a vector that `owner` keeps alive.
template <class T>
py::array_t<T> vector_view(const std::vector<T>& v, py::handle owner) {
  py::array_t<T> a({static_cast<py::ssize_t>(v.size())}, {sizeof(T)}, v.data(), owner);
  a.attr("setflags")(py::arg("write") = false);
  return a;
}

// ---- argument ranges ---------------------------------------------------------------------------

// `fn`: argument `arg` must be in [lo, hi] (ValueError otherwise). The ranges are the command
// line's (docs/reliability.md), so a Python call accepts exactly what `cvgnn` accepts.
inline void require_range(const char* fn, const char* arg, int64_t value, int64_t lo, int64_t hi) {
  if (value < lo || value > hi)
    throw py::value_error(std::string(fn) + ": " + arg + " must be in [" + std::to_string(lo) +
                          ", " + std::to_string(hi) + "], got " + std::to_string(value));
}
// `fn`: argument `arg` must be a number in [lo, hi] (NaN is not).
inline void require_in(const char* fn, const char* arg, double value, double lo, double hi) {
  if (!(value >= lo && value <= hi))
    throw py::value_error(std::string(fn) + ": " + arg + " must be a number in [" +
                          py::repr(py::float_(lo)).cast<std::string>() + ", " +
                          py::repr(py::float_(hi)).cast<std::string>() + "], got " +
                          py::repr(py::float_(value)).cast<std::string>());
}

// ---- integers and reals -------------------------------------------------------------------------

// Python's own spelling of a value for messages ("1.5", "True", "18446744073709551616").
inline std::string repr_of(py::handle obj) {
  return py::repr(obj).cast<std::string>();
}

// `obj` as a Python int: an int or anything with __index__ (NumPy's integers); a bool, a float
// or anything else is a TypeError naming `what` (pybind11's own message would list every
// overload instead, and would truncate 1.5 silently on some paths).
inline py::int_ python_int(py::handle obj, const std::string& what) {
  if (PyBool_Check(obj.ptr()) || !PyIndex_Check(obj.ptr()))
    throw py::type_error(what + " must be an integer, got " +
                         py::str(py::type::of(obj).attr("__name__")).cast<std::string>() + " " +
                         repr_of(obj));
  return py::reinterpret_steal<py::int_>(PyNumber_Index(obj.ptr()));
}

// `obj` as an integer in [lo, hi]: TypeError for a non-integer, core::Error (cvgnn.Error, a
// ValueError) naming `what` and the range for any Python int outside it, 2**64 included.
inline int64_t int_arg(py::handle obj, const std::string& what, int64_t lo, int64_t hi) {
  py::int_ v = python_int(obj, what);
  int overflow = 0;
  const long long x = PyLong_AsLongLongAndOverflow(v.ptr(), &overflow);
  if (overflow != 0 || x < lo || x > hi)
    throw core::Error(what + " must be in [" + std::to_string(lo) + ", " + std::to_string(hi) +
                      "], got " + repr_of(v));
  return static_cast<int64_t>(x);
}

// A 64-bit seed: an integer in [0, 2**64).
inline uint64_t seed_arg(py::handle obj, const std::string& what = "seed") {
  py::int_ v = python_int(obj, what);
  const unsigned long long x = PyLong_AsUnsignedLongLong(v.ptr());
  if (PyErr_Occurred()) {  // negative or beyond 64 bits
    PyErr_Clear();
    throw core::Error(what + " must be in [0, 2**64), got " + repr_of(v));
  }
  return static_cast<uint64_t>(x);
}

// `obj` as a real number (an int or float, NumPy's too; not a bool or a str): TypeError naming
// `what`. The range is the caller's (validate()).
inline double real_arg(py::handle obj, const std::string& what) {
  if (PyBool_Check(obj.ptr()) || PyComplex_Check(obj.ptr()) ||
      !(PyFloat_Check(obj.ptr()) || PyIndex_Check(obj.ptr()) ||
        (PyNumber_Check(obj.ptr()) && !py::isinstance<py::array>(obj))))
    throw py::type_error(what + " must be a number, got " +
                         py::str(py::type::of(obj).attr("__name__")).cast<std::string>() + " " +
                         repr_of(obj));
  const double x = PyFloat_AsDouble(obj.ptr());
  if (PyErr_Occurred()) throw py::error_already_set();
  return x;
}

// Properties of a config struct whose setters check the type (and, for integers, the range)
// with a short message naming "<type>: <field>", instead of def_readwrite's overload dump.
template <class C, class I>
void int_field(py::class_<C>& cls, const char* type, const char* name, I C::*member, int64_t lo,
               int64_t hi) {
  const std::string what = std::string(type) + ": " + name;
  cls.def_property(
      name, [member](const C& c) { return c.*member; },
      [member, what, lo, hi](C& c, py::handle v) {
        c.*member = static_cast<I>(int_arg(v, what, lo, hi));
      });
}
template <class C>
void seed_field(py::class_<C>& cls, const char* type, const char* name, uint64_t C::*member) {
  const std::string what = std::string(type) + ": " + name;
  cls.def_property(
      name, [member](const C& c) { return c.*member; },
      [member, what](C& c, py::handle v) { c.*member = seed_arg(v, what); });
}
template <class C>
void real_field(py::class_<C>& cls, const char* type, const char* name, double C::*member) {
  const std::string what = std::string(type) + ": " + name;
  cls.def_property(
      name, [member](const C& c) { return c.*member; },
      [member, what](C& c, py::handle v) { c.*member = real_arg(v, what); });
}

// ---- paths -------------------------------------------------------------------------------------

// A file-system path argument: a str or an os.PathLike (pathlib.Path) whose path is a str. A NUL
// byte is a ValueError: the C++ side would cut the path there and open another file.
struct FilePath {
  std::string value;
  bool empty() const { return value.empty(); }
};

inline FilePath file_path(py::handle obj, const char* what = "path") {
  py::object fs = py::reinterpret_steal<py::object>(PyOS_FSPath(obj.ptr()));
  if (!fs) {
    PyErr_Clear();
    throw py::type_error(std::string(what) + " must be a str or os.PathLike, got " +
                         py::repr(obj).cast<std::string>());
  }
  if (!py::isinstance<py::str>(fs))
    throw py::type_error(std::string(what) + " must be a str path, got bytes " +
                         py::repr(fs).cast<std::string>());
  FilePath p{fs.cast<std::string>()};
  if (p.value.find('\0') != std::string::npos)
    throw py::value_error(std::string(what) +
                          " contains a NUL byte: " + py::repr(fs).cast<std::string>());
  return p;
}

// ---- Variables ---------------------------------------------------------------------------------

// cvgnn.Variable: a handle to an autodiff node of any of the four element types.
struct PyVariable {
  std::variant<core::Variable<float>, core::Variable<double>, core::Variable<cfloat>,
               core::Variable<cdouble>>
      v;
};

template <class T>
const core::Variable<T>& get_variable(const PyVariable& pv, const std::string& what) {
  if (auto* p = std::get_if<core::Variable<T>>(&pv.v)) return *p;
  std::string actual;
  std::visit(
      [&](const auto& x) {
        actual = dtype_string<typename std::decay_t<decltype(x.value())>::value_type>();
      },
      pv.v);
  throw py::type_error(what + " must be a " + dtype_string<T>() + " Variable, got " + actual);
}

template <class T>
PyVariable wrap(core::Variable<T> v) {
  return PyVariable{std::move(v)};
}

// A new Variable holding a copy of `obj` (an array, or anything numpy.asarray converts) of any
// of the four dtypes; `what` names it in a dtype error, `value_what` in a shape or layout error.
inline PyVariable variable_from(py::handle obj, bool requires_grad, const std::string& what,
                                const std::string& value_what) {
  py::array a = as_array(obj);
  auto make = [&](auto t) {
    using T = decltype(t);
    return wrap(core::Variable<T>(to_tensor<T>(a, value_what), requires_grad));
  };
  if (py::isinstance<py::array_t<float>>(a)) return make(float{});
  if (py::isinstance<py::array_t<double>>(a)) return make(double{});
  if (py::isinstance<py::array_t<cfloat>>(a)) return make(cfloat{});
  if (py::isinstance<py::array_t<cdouble>>(a)) return make(cdouble{});
  throw py::type_error(what + ": dtype must be float32, float64, complex64 or complex128, got " +
                       dtype_string_of(a));
}

// A Generator argument advances the caller's generator; an int seed uses a fresh one.
template <class F>
auto with_generator(py::handle seed_or_generator, F&& f) {
  if (py::isinstance<core::Generator>(seed_or_generator))
    return f(seed_or_generator.cast<core::Generator&>());
  core::Generator gen(seed_arg(seed_or_generator));
  return f(gen);
}

// Runs `body` with the GIL released; a C++ exception propagates after the GIL is back.
template <class F>
auto without_gil(F&& body) {
  py::gil_scoped_release release;
  return body();
}

// Local actions from a policy's output: complex [N] or real [N, 2].
inline std::vector<cdouble> actions_from(py::handle obj, int64_t n, const std::string& what) {
  py::array a = as_array(obj);
  if (a.ndim() == 2 && (a.dtype().kind() == 'f')) {
    core::Tensor<double> t = to_tensor<double>(as_array(a, py::dtype::of<double>()), what, {n, 2});
    std::vector<cdouble> u(static_cast<size_t>(n));
    for (int64_t i = 0; i < n; ++i) u[i] = cdouble(t[2 * i], t[2 * i + 1]);
    return u;
  }
  if (a.dtype().kind() == 'c')
    return to_vector<cdouble>(as_array(a, py::dtype::of<cdouble>()), what, n);
  throw py::type_error(what + " must be complex of shape (N,) or real of shape (N, 2), got dtype " +
                       dtype_string_of(a) + " and shape " + shape_string(a));
}

// ---- work without the GIL ---------------------------------------------------------------

// A Python exception raised inside C++ work that runs without the GIL: kept here and re-raised
// once the GIL is back (unwinding through the library carries only this marker).
struct PythonErrorSlot {
  std::exception_ptr error;
};
struct Unwind {};

// Runs `work` without the GIL; a Python error stored in `slot` is re-raised afterwards.
template <class F>
auto run_released(const std::shared_ptr<PythonErrorSlot>& slot, F&& work) {
  try {
    py::gil_scoped_release release;
    return work();
  } catch (const Unwind&) {
  }
  if (slot->error) std::rethrow_exception(slot->error);
  throw std::runtime_error("policy stopped without an error");
}

}  // namespace cvgnn::python

namespace pybind11::detail {
template <>
struct type_caster<cvgnn::python::FilePath> {
  PYBIND11_TYPE_CASTER(cvgnn::python::FilePath, const_name("os.PathLike"));
  bool load(handle src, bool) {
    if (!PyUnicode_Check(src.ptr()) && !PyObject_HasAttrString(src.ptr(), "__fspath__"))
      return false;  // not a path: overload resolution goes on (and reports the signature)
    value = cvgnn::python::file_path(src);
    return true;
  }
  static handle cast(const cvgnn::python::FilePath& p, return_value_policy, handle) {
    return PyUnicode_DecodeFSDefaultAndSize(p.value.data(),
                                            static_cast<Py_ssize_t>(p.value.size()));
  }
};
}  // namespace pybind11::detail
