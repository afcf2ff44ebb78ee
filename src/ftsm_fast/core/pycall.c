/* One step kernel of a generated model (its CasADi C, MODEL.c) as a CPython object whose call
 * runs the step and nothing else: the packed input and output buffers are the object's own,
 * sized once, when it is made, from the kernel's own sparsity,
 * the CasADi work arrays are allocated then, and a call passes no argument, converts nothing,
 * allocates nothing and never raises (the kernel's fault output reports a fault).
 *
 * Compiled by ftsm_fast.core.pycall with -DMODEL=<model> -DKERNEL=<kernel> -DMODNAME=<module>, alone:
 * it includes MODEL.c. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <structmember.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

#define CAT_(a, b) a##b
#define CAT(a, b) CAT_(a, b)
#define STR_(x) #x
#define STR(x) STR_(x)
/* The model's whole generated C in this translation unit with its entry points static: the
 * compiler drops every kernel but KERNEL before it optimises (all ~40 kernels of a 7-joint arm
 * took 25 s at -O2; one takes under 2 s). */
#define CASADI_SYMBOL_EXPORT static
#include STR(MODEL.c)

#define FN CAT(MODEL, CAT(_, KERNEL))
#define FN_WORK CAT(FN, _work)
#define FN_N_IN CAT(FN, _n_in)
#define FN_N_OUT CAT(FN, _n_out)
#define FN_SP_IN CAT(FN, _sparsity_in)
#define FN_SP_OUT CAT(FN, _sparsity_out)

typedef struct {
  PyObject_HEAD
  vectorcallfunc vectorcall; /* set once initialised: a call then skips building arguments */
  double *block;        /* the packed inputs, then the packed outputs: owned, never moved */
  Py_ssize_t len_in, len_out, len_all, stride;
  const casadi_real **arg;
  casadi_real **res;
  casadi_int *iw;
  casadi_real *w;
} Stepper;

/* Entries of a CasADi sparsity: {nrow, ncol, 1} is CasADi's compact form of a dense pattern (a
 * regular pattern's colind starts with 0); otherwise colind[ncol]. */
static casadi_int nnz(const casadi_int *sp) { return sp[2] ? sp[0] * sp[1] : sp[2 + sp[1]]; }

/* n zeroed doubles on a 64-byte boundary: with malloc's 16-byte alignment, which moves with the
 * heap from process to process, the C step's median moved by a third (benchmarks/csrc/step_loop.c
 * saw 175 against 245 ns) */
static double *aligned_doubles(size_t n) {
  void *p = NULL;
  size_t bytes = (n * sizeof(double) + 63) / 64 * 64;
  if (posix_memalign(&p, 64, bytes ? bytes : 64)) return NULL;
  memset(p, 0, bytes ? bytes : 64);
  return p;
}

static void Stepper_dealloc(Stepper *self) {
  free(self->block); free(self->arg); free(self->res); free(self->iw); free(self->w);
  Py_TYPE(self)->tp_free((PyObject *)self);
}

/* A call through the vectorcall protocol (PEP 590): no argument tuple is made or parsed. Only an
 * initialised Stepper has it (an uninitialised one is called through tp_call, which refuses). */
static PyObject *Stepper_vectorcall(PyObject *callable, PyObject *const *args, size_t nargsf,
                                    PyObject *kwnames) {
  (void)args;
  if (PyVectorcall_NARGS(nargsf) || (kwnames && PyTuple_GET_SIZE(kwnames))) {
    PyErr_SetString(PyExc_TypeError, "a bound step takes no arguments: write its inputs");
    return NULL;
  }
  Stepper *self = (Stepper *)callable;
  FN(self->arg, self->res, self->iw, self->w, 0);
  Py_RETURN_NONE;
}

/* The buffers are the object's own memory, exported through the buffer protocol: NumPy views
 * of them keep the object alive and, owning no data, cannot be resized away from it. */
static int Stepper_init(Stepper *self, PyObject *args, PyObject *kwds) {
  if (PyTuple_GET_SIZE(args) || (kwds && PyDict_GET_SIZE(kwds))) {
    PyErr_SetString(PyExc_TypeError, "Stepper() takes no arguments");
    return -1;
  }
  if (self->block) {
    PyErr_SetString(PyExc_RuntimeError, "a Stepper is initialised once");
    return -1;
  }
  casadi_int n_in = FN_N_IN(), n_out = FN_N_OUT(), sz_arg, sz_res, sz_iw, sz_w;
  self->len_in = self->len_out = 0;
  for (casadi_int i = 0; i < n_in; i++) self->len_in += nnz(FN_SP_IN(i));
  for (casadi_int i = 0; i < n_out; i++) self->len_out += nnz(FN_SP_OUT(i));
  if (FN_WORK(&sz_arg, &sz_res, &sz_iw, &sz_w)) {
    PyErr_SetString(PyExc_RuntimeError, "the kernel's work sizes are not available");
    return -1;
  }
  self->len_all = self->len_in + self->len_out;
  self->stride = sizeof(double);
  self->block = aligned_doubles((size_t)self->len_all + 1);
  self->arg = malloc(sizeof(*self->arg) * (sz_arg > n_in ? sz_arg : n_in));
  self->res = malloc(sizeof(*self->res) * (sz_res > n_out ? sz_res : n_out));
  self->iw = malloc(sizeof(*self->iw) * (sz_iw + 1));
  self->w = aligned_doubles((size_t)sz_w + 1);
  if (!self->block || !self->arg || !self->res || !self->iw || !self->w) {
    PyErr_NoMemory();
    return -1;
  }
  const casadi_real *x = self->block;
  casadi_real *y = self->block + self->len_in;
  for (casadi_int i = 0, off = 0; i < n_in; off += nnz(FN_SP_IN(i)), i++) self->arg[i] = x + off;
  for (casadi_int i = 0, off = 0; i < n_out; off += nnz(FN_SP_OUT(i)), i++) self->res[i] = y + off;
  self->vectorcall = Stepper_vectorcall;
  return 0;
}

static int Stepper_getbuffer(Stepper *self, Py_buffer *view, int flags) {
  if (!self->block) {
    PyErr_SetString(PyExc_BufferError, "the Stepper is not initialised");
    return -1;
  }
  view->obj = (PyObject *)self;
  Py_INCREF(self);
  view->buf = self->block;
  view->len = self->len_all * (Py_ssize_t)sizeof(double);
  view->readonly = 0;
  view->itemsize = sizeof(double);
  view->format = (flags & PyBUF_FORMAT) ? "d" : NULL;
  view->ndim = 1;
  view->shape = (flags & PyBUF_ND) ? &self->len_all : NULL;
  view->strides = (flags & PyBUF_STRIDES) ? &self->stride : NULL;
  view->suboffsets = NULL;
  view->internal = NULL;
  return 0;
}

static PyBufferProcs Stepper_as_buffer = {(getbufferproc)Stepper_getbuffer, NULL};

static PyMemberDef Stepper_members[] = {
    {"n_inputs", T_PYSSIZET, offsetof(Stepper, len_in), READONLY, "packed input entries"},
    {"n_outputs", T_PYSSIZET, offsetof(Stepper, len_out), READONLY, "packed output entries"},
    {NULL, 0, 0, 0, NULL}};

static PyObject *Stepper_call(Stepper *self, PyObject *args, PyObject *kwds) {
  if (PyTuple_GET_SIZE(args) || (kwds && PyDict_GET_SIZE(kwds))) {
    PyErr_SetString(PyExc_TypeError, "a bound step takes no arguments: write its inputs");
    return NULL;
  }
  if (!self->block) {
    PyErr_SetString(PyExc_RuntimeError, "the Stepper is not initialised");
    return NULL;
  }
  FN(self->arg, self->res, self->iw, self->w, 0);
  Py_RETURN_NONE;
}

static PyTypeObject StepperType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = STR(MODNAME) ".Stepper",
    .tp_doc = "Stepper(): the step kernel with its own packed float64 buffer (inputs, then "
              "outputs; the buffer protocol exports it); calling it runs one sample.",
    .tp_basicsize = sizeof(Stepper),
    .tp_vectorcall_offset = offsetof(Stepper, vectorcall),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_VECTORCALL,
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)Stepper_init,
    .tp_dealloc = (destructor)Stepper_dealloc,
    .tp_call = (ternaryfunc)Stepper_call,
    .tp_as_buffer = &Stepper_as_buffer,
    .tp_members = Stepper_members,
};

#ifdef LUMP
#define LUMP_FN CAT(MODEL, _lumped)
/* lump(params, out): out := the lumped vector of params (the model's `lumped` kernel), so a
 * lumped step is set up without loading its Numba twin. Both float64 buffers of the kernel's
 * own lengths; anything else is refused. Not a hot path: it allocates its work arrays. */
static PyObject *lump(PyObject *self, PyObject *args) {
  Py_buffer p, o;
  if (!PyArg_ParseTuple(args, "y*w*", &p, &o)) return NULL;
  PyObject *result = NULL;
  casadi_int n_p = nnz(CAT(LUMP_FN, _sparsity_in)(0)), n_o = nnz(CAT(LUMP_FN, _sparsity_out)(0));
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  if (p.len != n_p * (Py_ssize_t)sizeof(double) || o.len != n_o * (Py_ssize_t)sizeof(double)) {
    PyErr_Format(PyExc_ValueError, "lump: expected params (%lld) and out (%lld) float64 entries",
                 (long long)n_p, (long long)n_o);
  } else if (CAT(LUMP_FN, _work)(&sz_arg, &sz_res, &sz_iw, &sz_w)) {
    PyErr_SetString(PyExc_RuntimeError, "lump: the kernel's work sizes are not available");
  } else {
    const casadi_real **arg = malloc(sizeof(*arg) * (sz_arg > 1 ? sz_arg : 1));
    casadi_real **res = malloc(sizeof(*res) * (sz_res > 1 ? sz_res : 1));
    casadi_int *iw = malloc(sizeof(*iw) * (sz_iw + 1));
    casadi_real *w = malloc(sizeof(*w) * (sz_w + 1));
    if (arg && res && iw && w) {
      arg[0] = p.buf;
      res[0] = o.buf;
      LUMP_FN(arg, res, iw, w, 0);
      result = Py_None;
      Py_INCREF(result);
    } else {
      PyErr_NoMemory();
    }
    free(arg); free(res); free(iw); free(w);
  }
  PyBuffer_Release(&p);
  PyBuffer_Release(&o);
  return result;
}

static PyMethodDef methods[] = {
    {"lump", lump, METH_VARARGS, "lump(params, out): out := the lumped vector of params"},
    {NULL, NULL, 0, NULL}};
#define METHODS methods
#else
#define METHODS NULL
#endif

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, STR(MODNAME), NULL, -1, METHODS};

PyMODINIT_FUNC CAT(PyInit_, MODNAME)(void) {
  if (PyType_Ready(&StepperType) < 0) return NULL;
  PyObject *m = PyModule_Create(&module);
  if (!m) return NULL;
  Py_INCREF(&StepperType);
  if (PyModule_AddObject(m, "Stepper", (PyObject *)&StepperType) < 0) {
    Py_DECREF(&StepperType);
    Py_DECREF(m);
    return NULL;
  }
  return m;
}
