// A stand-alone driver of the posture QP's CUDA kernel (vfi_jax/qp/csrc/qp_ipm.cu), for profilers:
// Nsight Compute crashes inside the JAX process, so this program launches the same kernel on
// the same arguments outside it. scripts/profile_qp_cuda.py writes the arguments (--dump) and
// builds and runs this file; docs/qp.md, "The CUDA kernel", says what it measured.
//
//   nvcc -O3 -arch=sm_90 -std=c++17 -DQP_N=25 -DQP_MR=2 -DQP_P=1 [-DQP_MAXRREG=200 -maxrregcount=200]
//        -o qp_cuda_driver scripts/qp_cuda_driver.cu
//   qp_cuda_driver DIR [WARPS [REPS]]
//
// DIR holds meta.txt (lines "key value": B, m, p and the kernel's constants) and one raw
// float64 file per argument (H.bin, q.bin, W.bin, soft.bin, ps.bin, A.bin, b.bin, lo.bin,
// hi.bin, x0.bin, obj0.bin), shaped as vfi_jax.qp.backends.cuda.solve passes them. The program launches
// the kernel REPS times (default 5) after one warm-up launch, prints one JSON line with the
// best and median times and QP/s, and writes DIR/iterations.bin and DIR/status.bin (int32) and
// DIR/x.bin (float64) of the last launch.
#define QP_STANDALONE
#ifndef QP_KERNEL_SOURCE  // another version of the kernel's source, to compare versions in one run
#define QP_KERNEL_SOURCE "../vfi_jax/qp/csrc/qp_ipm.cu"
#endif
#include QP_KERNEL_SOURCE

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

namespace {

[[noreturn]] void fail(const std::string& what) {
  std::fprintf(stderr, "qp_cuda_driver: %s\n", what.c_str());
  std::exit(1);
}

void check(cudaError_t e, const char* what) {
  if (e != cudaSuccess) fail(std::string(what) + ": " + cudaGetErrorString(e));
}

std::map<std::string, std::string> read_meta(const std::string& dir) {
  std::ifstream f(dir + "/meta.txt");
  if (!f) fail("cannot read " + dir + "/meta.txt");
  std::map<std::string, std::string> meta;
  std::string key, value;
  while (f >> key >> value) meta[key] = value;
  return meta;
}

double num(const std::map<std::string, std::string>& meta, const std::string& key) {
  auto it = meta.find(key);
  if (it == meta.end()) fail("meta.txt has no field '" + key + "'");
  return std::stod(it->second);
}

// A raw float64 file of exactly `count` values, copied to the device.
double* upload(const std::string& dir, const std::string& name, size_t count) {
  std::ifstream f(dir + "/" + name + ".bin", std::ios::binary | std::ios::ate);
  if (!f) fail("cannot read " + dir + "/" + name + ".bin");
  const size_t bytes = size_t(f.tellg());
  if (bytes != count * sizeof(double))
    fail(name + ".bin holds " + std::to_string(bytes) + " bytes, expected " + std::to_string(count * 8));
  std::vector<double> host(count);
  f.seekg(0);
  f.read(reinterpret_cast<char*>(host.data()), std::streamsize(bytes));
  double* dev = nullptr;
  check(cudaMalloc(&dev, bytes), "cudaMalloc");
  check(cudaMemcpy(dev, host.data(), bytes, cudaMemcpyHostToDevice), "cudaMemcpy");
  return dev;
}

template <typename T> void download(const std::string& path, const T* dev, size_t count) {
  std::vector<T> host(count);
  check(cudaMemcpy(host.data(), dev, count * sizeof(T), cudaMemcpyDeviceToHost), "cudaMemcpy");
  std::ofstream f(path, std::ios::binary);
  f.write(reinterpret_cast<const char*>(host.data()), std::streamsize(count * sizeof(T)));
  if (!f) fail("cannot write " + path);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) fail("usage: qp_cuda_driver DIR [WARPS [REPS]]");
  const std::string dir = argv[1];
  const int warps = argc > 2 ? std::atoi(argv[2]) : 2, reps = argc > 3 ? std::atoi(argv[3]) : 5;
  if (warps < 1 || warps > 4) fail("WARPS must be 1 to 4");
  const auto meta = read_meta(dir);
  const int64_t B = int64_t(num(meta, "B"));
  const int n = QP_N, m = int(num(meta, "m")), p = int(num(meta, "p"));
  if (int(num(meta, "n")) != n) fail("meta.txt's n differs from this build's QP_N");
  if (m > 32 * QP_MR || p > QP_P) fail("m or p exceeds this build's QP_MR or QP_P");
  Consts c{num(meta, "tol"),       num(meta, "reg"),     num(meta, "delta"),
           num(meta, "max_shift"), num(meta, "tol_inf"), num(meta, "theta"),
           num(meta, "theta2"),    num(meta, "first_shift"), num(meta, "step_fraction"),
           int(num(meta, "max_iter")), int(num(meta, "warm"))};
  const size_t nm = size_t(2 * m + n);
  double *H = upload(dir, "H", B * n * n), *q = upload(dir, "q", B * n), *W = upload(dir, "W", B * m * n),
         *soft = upload(dir, "soft", B * m), *ps = upload(dir, "ps", B * m), *A = upload(dir, "A", B * QP_P * n),
         *b = upload(dir, "b", B * QP_P), *lo = upload(dir, "lo", B * nm), *hi = upload(dir, "hi", B * nm),
         *x0 = upload(dir, "x0", B * (n + m)), *obj0 = upload(dir, "obj0", B);
  double *x, *y, *z;
  int32_t *its, *status;
  check(cudaMalloc(&x, B * (n + m) * 8), "cudaMalloc");
  check(cudaMalloc(&y, B * QP_P * 8), "cudaMalloc");
  check(cudaMalloc(&z, B * nm * 8), "cudaMalloc");
  check(cudaMalloc(&its, B * 4), "cudaMalloc");
  check(cudaMalloc(&status, B * 4), "cudaMalloc");

  auto kernel = qp_ipm_kernel<double, QP_MR, QP_P>;
  const size_t shmem = size_t(smem_words(n, QP_MR, QP_P, QP_H_SHARED)) * sizeof(double) * warps;
  check(cudaFuncSetAttribute(kernel, cudaFuncAttributeMaxDynamicSharedMemorySize, int(shmem)), "shared memory");
  const unsigned blocks = unsigned((B + warps - 1) / warps);
  cudaEvent_t t0, t1;
  check(cudaEventCreate(&t0), "event");
  check(cudaEventCreate(&t1), "event");
  std::vector<float> ms;
  for (int r = 0; r <= reps; ++r) {  // launch 0 warms up
    check(cudaEventRecord(t0), "event");
    kernel<<<blocks, 32 * warps, shmem>>>(H, q, W, soft, ps, A, b, lo, hi, x0, obj0, x, y, z, its, status, B, m,
                                          p, c);
    check(cudaGetLastError(), "launch");
    check(cudaEventRecord(t1), "event");
    check(cudaEventSynchronize(t1), "kernel");
    float t = 0;
    check(cudaEventElapsedTime(&t, t0, t1), "event");
    if (r) ms.push_back(t);
  }
  download(dir + "/iterations.bin", its, B);
  download(dir + "/status.bin", status, B);
  download(dir + "/x.bin", x, B * (n + m));
  std::sort(ms.begin(), ms.end());
  const double best = ms.empty() ? 0 : ms.front(), med = ms.empty() ? 0 : ms[ms.size() / 2];
  std::printf("{\"B\": %lld, \"warps\": %d, \"reps\": %d, \"best_ms\": %.4f, \"median_ms\": %.4f, "
              "\"qps_best\": %.1f, \"qps_median\": %.1f, \"shmem_bytes\": %zu}\n",
              (long long)B, warps, reps, best, med, best > 0 ? B / (best * 1e-3) : 0.0,
              med > 0 ? B / (med * 1e-3) : 0.0, shmem);
  return 0;
}
