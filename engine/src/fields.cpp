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
