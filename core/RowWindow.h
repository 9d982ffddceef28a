// Rows of an image whose decoder gives them only in order, top row first (PNG, JPEG), asked for
// a band at a time (ImageReader::readRows: a tile's rows with its halo). The rows asked for are
// decoded down to their end and kept until an ask starts below them: the tiles of one row of
// tiles ask for the same rows (one decode between them), the next row of tiles for rows further
// down (the decode goes on from where it stopped), so a frame of tiles decodes the file about
// once. An ask above the kept rows starts the decoder again from the top.
#pragma once

#include <algorithm>
#include <cstddef>
#include <vector>

namespace gouache::imagefile {

class RowWindow {
public:
    explicit RowWindow(std::size_t rowBytes) : rowBytes_(rowBytes) {}

    // Rows [y0, y1) as the decoder gives them, rowBytes apart (valid until the next call), or
    // null when restarting or decoding failed. restart(): the decoder back at the top, true on
    // success. decode(from, to, rowAt): decodes rows [from, to) in order, row y into rowAt(y);
    // true on success (a codec with longjmp errors keeps its setjmp in there).
    template <class Restart, class Decode>
    const unsigned char* rows(int y0, int y1, Restart&& restart, Decode&& decode) {
        if (y0 < top_) {
            if (!restart()) return nullptr;
            window_.clear();
            top_ = next_ = 0;
        }
        // Drop the kept rows above y0.
        const int keepTop = std::max(top_, std::min(y0, next_));
        if (keepTop > top_) {
            window_.erase(window_.begin(), window_.begin() + std::ptrdiff_t(std::size_t(keepTop - top_) * rowBytes_));
            top_ = keepTop;
        }
        if (next_ < y1) {
            if (next_ < y0) top_ = y0;  // rows above y0 pass through the scratch row
            window_.resize(std::size_t(y1 - top_) * rowBytes_);
            scratch_.resize(rowBytes_);
            auto rowAt = [&](int y) {
                return y >= top_ ? window_.data() + std::size_t(y - top_) * rowBytes_ : scratch_.data();
            };
            const bool ok = decode(next_, y1, rowAt);
            next_ = y1;
            if (!ok) return nullptr;
        }
        return window_.data() + std::size_t(y0 - top_) * rowBytes_;
    }
    // Whether the decoder has given rows (a whole decode then starts it from the top again).
    bool started() const { return next_ > 0; }
    // Frees the kept rows (the whole image was decoded instead).
    void release() {
        window_ = {};
        scratch_ = {};
    }

private:
    std::size_t rowBytes_;
    std::vector<unsigned char> window_, scratch_;  // rows [top_, next_); a row to decode into and drop
    int top_ = 0, next_ = 0;
};

}  // namespace gouache::imagefile
