#include "ulsph/exact_sum.hpp"

#include <cmath>
#include <limits>

namespace ulsph {

void ExactSum::normalize() {
    for (int k = 0; k + 1 < digits; ++k) {
        const std::int64_t carry = w_[k] >> 32;  // floor division (arithmetic shift)
        w_[k] -= carry * (std::int64_t(1) << 32);
        w_[k + 1] += carry;
    }
    pending_ = 1;
}

double ExactSum::value() const {
    if (w_[digits] > 0 || (w_[digits + 1] > 0 && w_[digits + 2] > 0)) return std::numeric_limits<double>::quiet_NaN();
    if (w_[digits + 1] > 0) return std::numeric_limits<double>::infinity();
    if (w_[digits + 2] > 0) return -std::numeric_limits<double>::infinity();
    ExactSum s = *this;
    s.normalize();
    const bool negative = s.w_[digits - 1] < 0;
    if (negative) {
        for (int k = 0; k < digits; ++k) s.w_[k] = -s.w_[k];
        s.normalize();
    }
    // The magnitude's digits are now all in [0, 2^32).
    int h = digits - 1;
    while (h >= 0 && s.w_[h] == 0) --h;
    if (h < 0) return 0.0;
    const auto digit = [&](int k) { return k < 0 ? std::uint64_t(0) : static_cast<std::uint64_t>(s.w_[k]); };
    const int top = 32 * h + (31 - std::countl_zero(static_cast<std::uint32_t>(digit(h))));  // highest set bit
    double result = 0.0;
    if (top <= 52) {
        // Below 2^53 units of 2^-1074: exact (subnormal or small normal).
        const std::uint64_t v = (digit(1) << 32) | digit(0);
        result = std::ldexp(static_cast<double>(v), -1074);
    } else {
        // The 96 bits of digits h, h-1, h-2 (bit 0 of them is bit 32 (h - 2) of the sum); the
        // mantissa's lowest bit is bit top - 52, so `shift` = top - 52 - 32 (h - 2) is in [12, 43].
        const Wide v = (static_cast<Wide>(digit(h)) << 64) |
                                    (static_cast<Wide>(digit(h - 1)) << 32) | digit(h - 2);
        const int shift = top - 52 - 32 * (h - 2);
        std::uint64_t mantissa = static_cast<std::uint64_t>(v >> shift);
        const bool round = ((v >> (shift - 1)) & 1) != 0;
        bool sticky = (v & ((static_cast<Wide>(1) << (shift - 1)) - 1)) != 0;
        for (int k = 0; k <= h - 3 && !sticky; ++k) sticky = s.w_[k] != 0;
        int exponent = top - 52 - 1074;  // of the mantissa's lowest bit
        if (round && (sticky || (mantissa & 1) != 0)) {
            ++mantissa;
            if (mantissa == (std::uint64_t(1) << 53)) mantissa >>= 1, ++exponent;
        }
        result = std::ldexp(static_cast<double>(mantissa), exponent);
    }
    return negative ? -result : result;
}

}  // namespace ulsph
