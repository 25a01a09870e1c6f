#include "ulsph/fields.hpp"

#include <stdexcept>

namespace ulsph {

std::string missing_field_message(Field f) {
    return std::string("field '") + field_info(f).name + "' is not allocated in this pipeline";
}

template <int D>
double* FieldStore<D>::component(Field f, int a) {
    auto& col = columns_[idx(f)];
    if (col.empty()) throw std::logic_error(missing_field_message(f));
    return col[static_cast<std::size_t>(a)].data();
}

template <int D>
const double* FieldStore<D>::component(Field f, int a) const {
    const auto& col = columns_[idx(f)];
    if (col.empty()) throw std::logic_error(missing_field_message(f));
    return col[static_cast<std::size_t>(a)].data();
}

template <int D>
void FieldStore<D>::permute(const std::vector<Index>& perm) {
    const Index n = static_cast<Index>(perm.size());
    AlignedBuffer tmp;
    for (auto& col : columns_)
        for (auto& buf : col) {
            tmp.resize(buf.size());
            for (Index i = 0; i < n; ++i) tmp[i] = buf[perm[static_cast<std::size_t>(i)]];
            buf.swap(tmp);
        }
}

template class FieldStore<2>;
template class FieldStore<3>;

}  // namespace ulsph

#include <sys/mman.h>

namespace ulsph {

namespace {
constexpr std::size_t huge_threshold = std::size_t(4) << 20;
constexpr std::size_t huge_alignment = std::size_t(2) << 20;
std::size_t alignment_for(std::size_t bytes) { return bytes >= huge_threshold ? huge_alignment : buffer_alignment; }
}  // namespace

// Large arrays are aligned to 2 MiB and advised as huge pages: first-touch page faults of a
// 100 MB per-pair array otherwise cost about a second on this machine's VMs.
void* huge_page_allocate(std::size_t bytes) {
    void* p = ::operator new[](bytes, std::align_val_t(alignment_for(bytes)));
#ifdef MADV_HUGEPAGE
    if (bytes >= huge_threshold) madvise(p, bytes, MADV_HUGEPAGE);
#endif
    return p;
}

void huge_page_free(void* p, std::size_t bytes) noexcept {
    if (p) ::operator delete[](p, std::align_val_t(alignment_for(bytes)));
}

void AlignedBuffer::reserve_exact(Index capacity) {
    if (capacity == capacity_) return;
    release();
    if (capacity <= 0) return;
    data_ = static_cast<double*>(huge_page_allocate(sizeof(double) * static_cast<std::size_t>(capacity)));
    capacity_ = capacity;
}

void AlignedBuffer::release() {
    huge_page_free(data_, sizeof(double) * static_cast<std::size_t>(capacity_));
    data_ = nullptr;
    capacity_ = 0;
    size_ = 0;
}

}  // namespace ulsph
