/* How to prefix internal symbols */
#ifdef CASADI_CODEGEN_PREFIX
  #define CASADI_NAMESPACE_CONCAT(NS, ID) _CASADI_NAMESPACE_CONCAT(NS, ID)
  #define _CASADI_NAMESPACE_CONCAT(NS, ID) NS ## ID
  #define CASADI_PREFIX(ID) CASADI_NAMESPACE_CONCAT(CODEGEN_PREFIX, ID)
#else
  #define CASADI_PREFIX(ID) tiny_kernels_ ## ID
#endif


#ifndef casadi_real
#define casadi_real casadi_real
#endif

#ifndef casadi_int
#define casadi_int int
#endif

/* Add prefix to internal symbols */
#define casadi_f0 CASADI_PREFIX(f0)
#define casadi_s0 CASADI_PREFIX(s0)
#define casadi_s1 CASADI_PREFIX(s1)
#define casadi_s2 CASADI_PREFIX(s2)
#define casadi_sign CASADI_PREFIX(sign)
#define casadi_sq CASADI_PREFIX(sq)

static casadi_real casadi_sq(casadi_real x) { return x*x;}

static casadi_real casadi_sign(casadi_real x) { return x<0 ? -1 : x>0 ? 1 : x;}

/* Configuration this file was compiled with */
void tiny_kernels_casadi_version(int* major, int* minor, int* patch) {
  *major = 3;
  *minor = 8;
  *patch = 2;
}
int tiny_kernels_casadi_int_size(void) { return (int) sizeof(casadi_int); }
int tiny_kernels_casadi_real_size(void) { return (int) sizeof(casadi_real); }

static const casadi_int casadi_s0[3] = {2, 1, 1};
static const casadi_int casadi_s1[3] = {1, 1, 1};
static const casadi_int casadi_s2[3] = {0, 1, 1};

/* tiny:(x[2],y,z[0])->(a,b[2]) */
static int casadi_f0(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem) {
  casadi_real a0, a1, a2;
  a0=arg[0]? arg[0][0] : 0;
  a0=sin(a0);
  a1=arg[1]? arg[1][0] : 0;
  a0=(a0*a1);
  a2=3.;
  a0=(a0+a2);
  if (res[0]!=0) res[0][0]=a0;
  a0=arg[0]? arg[0][1] : 0;
  a0=casadi_sq(a0);
  if (res[1]!=0) res[1][0]=a0;
  a1=casadi_sign(a1);
  if (res[1]!=0) res[1][1]=a1;
  return 0;
}

int tiny(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem){
  return casadi_f0(arg, res, iw, w, mem);
}

int tiny_checkout(void) {
  return 0;
}

void tiny_release(int mem) {
}

void tiny_incref(void) {
}

void tiny_decref(void) {
}

casadi_int tiny_n_in(void) { return 3;}

casadi_int tiny_n_out(void) { return 2;}

casadi_real tiny_default_in(casadi_int i) {
  switch (i) {
    default: return 0;
  }
}

const char* tiny_name_in(casadi_int i) {
  switch (i) {
    case 0: return "x";
    case 1: return "y";
    case 2: return "z";
    default: return 0;
  }
}

const char* tiny_name_out(casadi_int i) {
  switch (i) {
    case 0: return "a";
    case 1: return "b";
    default: return 0;
  }
}

const casadi_int* tiny_sparsity_in(casadi_int i) {
  switch (i) {
    case 0: return casadi_s0;
    case 1: return casadi_s1;
    case 2: return casadi_s2;
    default: return 0;
  }
}

const casadi_int* tiny_sparsity_out(casadi_int i) {
  switch (i) {
    case 0: return casadi_s1;
    case 1: return casadi_s0;
    default: return 0;
  }
}

int tiny_work(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w) {
  if (sz_arg) *sz_arg = 3;
  if (sz_res) *sz_res = 2;
  if (sz_iw) *sz_iw = 0;
  if (sz_w) *sz_w = 0;
  return 0;
}

int tiny_work_bytes(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w) {
  if (sz_arg) *sz_arg = 3*sizeof(const casadi_real*);
  if (sz_res) *sz_res = 2*sizeof(casadi_real*);
  if (sz_iw) *sz_iw = 0*sizeof(casadi_int);
  if (sz_w) *sz_w = 0*sizeof(casadi_real);
  return 0;
}


