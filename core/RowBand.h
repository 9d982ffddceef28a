// The full-width rows of one part's channels [begin, end) a tile last read from a file, kept for
// the next tile (ImageReader::readRows asks through it). The tiles of one row of tiles ask for the
// same rows, so a scanline EXR's chunks or a TIFF's strips are inflated once between them rather
// than once per column of tiles; an ask the band does not hold reads its own rows and replaces it.
// One band per read node (what farm slurm --mem counts of a tiled read).
#pragma once

#include <cstddef>
#include <vector>

namespace gouache::imagefile {

class RowBand {
public:
    // Rows [y0, y1) of `part`'s channels [begin, end), rowFloats apart, valid until the next call;
    // read(y0, y1, out) reads them (out: (y1 - y0) · rowFloats floats) and says whether it could.
    // Null where it could not (nothing is kept then).
    template <class Read>
    const float* rows(int part, int begin, int end, int y0, int y1, std::size_t rowFloats, Read&& read) {
        const bool held =
            part == part_ && begin == begin_ && end == end_ && rowFloats == rowFloats_ && top_ <= y0 && y1 <= bottom_;
        if (!held) {
            part_ = -1;
            samples_.clear();  // not copied into a larger buffer
            samples_.resize(rowFloats * std::size_t(y1 - y0));
            if (!read(y0, y1, samples_.data())) {
                samples_ = {};
                return nullptr;
            }
            part_ = part, begin_ = begin, end_ = end, top_ = y0, bottom_ = y1, rowFloats_ = rowFloats;
        }
        return samples_.data() + std::size_t(y0 - top_) * rowFloats_;
    }

private:
    int part_ = -1, begin_ = 0, end_ = 0;  // part -1: nothing held
    int top_ = 0, bottom_ = 0;             // rows [top_, bottom_)
    std::size_t rowFloats_ = 0;
    std::vector<float> samples_;
};

}  // namespace gouache::imagefile
