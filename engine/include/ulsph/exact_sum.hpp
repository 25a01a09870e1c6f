/// Exact sums of doubles: the total of any set of terms rounded once, so its bits depend on the
/// terms alone, never on their order or grouping (threads, chunks, processes, parts of a body).
#pragma once

#include <array>
#include <bit>
#include <cstdint>
#include <span>

namespace ulsph {

/// Every term is added without rounding into a fixed-point accumulator that spans the whole range
/// of doubles (digits of 32 bits, bit 0 worth 2^-1074, the smallest subnormal); value() rounds the
/// exact total once, to nearest with ties to even (the correctly rounded sum). Two accumulators
/// add exactly (operator+=), and so do their words as integers (words(): a sum over processes is
/// an integer sum, MPI_SUM, after normalize()). A NaN term, or infinities of both signs, make the
/// sum NaN; an infinity of one sign makes it that infinity.
///
/// A term costs a few integer operations (three digits updated); a chunk of a reduction keeps one
/// accumulator per sum (about 600 bytes).
class ExactSum {
public:
    __extension__ using Wide = unsigned __int128;  ///< GCC's and Clang's 128-bit integer
    /// Digits: a finite term reaches digit (2045 + 84) / 32 = 66; the rest is headroom for carries.
    static constexpr int digits = 70;
    /// The integer words: the digits, then counts of NaN, +infinity and -infinity terms.
    static constexpr int word_count = digits + 3;

    void add(double x) {
        const std::uint64_t bits = std::bit_cast<std::uint64_t>(x);
        const auto field = static_cast<int>((bits >> 52) & 0x7FF);
        const std::uint64_t fraction = bits & ((std::uint64_t(1) << 52) - 1);
        const bool negative = (bits >> 63) != 0;
        if (field == 0x7FF) {
            if (fraction != 0) ++w_[digits];
            else ++w_[digits + (negative ? 2 : 1)];
            return;
        }
        // x = m 2^(p - 1074), p = 0 for subnormals (and the smallest normal exponent).
        const std::uint64_t m = field == 0 ? fraction : fraction | (std::uint64_t(1) << 52);
        const int p = field == 0 ? 0 : field - 1;
        const Wide t = static_cast<Wide>(m) << (p & 31);
        const int k = p >> 5;
        const auto d0 = static_cast<std::int64_t>(static_cast<std::uint32_t>(t));
        const auto d1 = static_cast<std::int64_t>(static_cast<std::uint32_t>(t >> 32));
        const auto d2 = static_cast<std::int64_t>(static_cast<std::uint64_t>(t >> 64));
        if (negative) {
            w_[k] -= d0, w_[k + 1] -= d1, w_[k + 2] -= d2;
        } else {
            w_[k] += d0, w_[k + 1] += d1, w_[k + 2] += d2;
        }
        // A digit moves by less than 2^32 per term: carry before 2^30 terms can reach 2^62.
        if (++pending_ == (1 << 30)) normalize();
    }

    ExactSum& operator+=(const ExactSum& o) {
        ExactSum b = o;
        b.normalize();
        normalize();
        for (int k = 0; k < word_count; ++k) w_[k] += b.w_[k];
        pending_ = 2;  // each digit now holds up to 2 normalized ones
        return *this;
    }

    /// Carries every digit into [0, 2^32) but the last, which takes the sign.
    void normalize();
    /// The correctly rounded total (+0 for no terms or an exact zero).
    double value() const;

    /// The words, normalized first: summing those of several accumulators (as integers, at most
    /// 2^31 of them) gives the words of their exact sum.
    std::span<std::int64_t, word_count> words() {
        normalize();
        return std::span<std::int64_t, word_count>(w_);
    }
    /// After words() were overwritten by such a sum.
    void words_changed() { pending_ = 1 << 29; }

private:
    std::array<std::int64_t, word_count> w_{};
    std::int32_t pending_ = 0;
};

}  // namespace ulsph
