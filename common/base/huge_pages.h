// Large per-texel buffers (a 4096^2 map holds several 16.7 M-entry arrays, ~0.5 GB) on transparent
// huge pages where the kernel grants them on request (THP "madvise" mode, Debian's default). Their
// first touch is otherwise one 4 KiB page fault per page: measured on a 2-core VM, zero-filling
// 268 MB took 0.76 s in 4 KiB pages and 0.42 s with this advice (0.04 s with glibc's own
// glibc.malloc.hugetlb=1, which also keeps the pages for reuse). Elsewhere the advice is a no-op.
#pragma once

#include <cstddef>
#include <vector>

namespace facerig {

// Advises the kernel to back [data, data + bytes) with huge pages (the 2 MiB-aligned part inside it;
// nothing below 4 MiB). Never fails: the advice is only a hint.
void AdviseHugePages(void* data, size_t bytes);

// v->reserve(n) on huge pages: call on an empty vector, then assign/resize within n (no reallocation,
// so the first touch happens after the advice).
template <typename T>
void ReserveHuge(std::vector<T>* v, size_t n) {
  v->reserve(n);
  AdviseHugePages(v->data(), v->capacity() * sizeof(T));
}

// v->assign(n, value), a fresh buffer on huge pages if v's is too small.
template <typename T>
void AssignHuge(std::vector<T>* v, size_t n, const T& value) {
  if (v->capacity() < n) {
    std::vector<T> fresh;
    ReserveHuge(&fresh, n);
    v->swap(fresh);
  }
  v->assign(n, value);
}

}  // namespace facerig
