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

// Large arrays are aligned to 2 MiB and advised as huge pages: first-touch page faults of a
// 100 MB per-pair array otherwise cost about a second on this machine's VMs.
void AlignedBuffer::reserve_exact(Index capacity) {
    if (capacity == capacity_) return;
    release();
    if (capacity <= 0) return;
    const std::size_t bytes = sizeof(double) * static_cast<std::size_t>(capacity);
    const bool huge = bytes >= (std::size_t(4) << 20);
    const std::size_t align = huge ? (std::size_t(2) << 20) : buffer_alignment;
    data_ = static_cast<double*>(::operator new[](bytes, std::align_val_t(align)));
#ifdef MADV_HUGEPAGE
    if (huge) madvise(data_, bytes, MADV_HUGEPAGE);
#endif
    capacity_ = capacity;
    huge_ = huge;
}

void AlignedBuffer::release() {
    if (data_) ::operator delete[](data_, std::align_val_t(huge_ ? (std::size_t(2) << 20) : buffer_alignment));
    data_ = nullptr;
    capacity_ = 0;
    size_ = 0;
}

}  // namespace ulsph
