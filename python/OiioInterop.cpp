// _gouache_oiio: the gouache module's bridge to OpenImageIO's Python bindings (Debian's
// python3-openimageio), in a module of its own so that `import gouache` never loads OpenImageIO's
// shared libraries; gouache imports this one only when it is handed an ImageBuf, and then
// OpenImageIO is loaded already. The ImageBuf crosses as the C++ object (both modules are built
// with the same pybind11, so they share its type registry), and pixels move in one copy each way:
// OpenImageIO converts a file's or buffer's pixels straight into gouache's image, and a value read
// back from the GPU goes straight into a new ImageBuf.
#include <OpenImageIO/imagebuf.h>
#include <pybind11/pybind11.h>

#include <algorithm>
#include <stdexcept>
#include <string>

namespace py = pybind11;
namespace oiio = OIIO;

namespace {

// A C-contiguous float buffer of shape (height, width, 4).
float* rgbaBuffer(const py::buffer_info& info, int width, int height) {
    if (info.format != py::format_descriptor<float>::format() || info.ndim != 3 || info.shape[0] != height ||
        info.shape[1] != width || info.shape[2] != 4 || info.strides[2] != 4 || info.strides[1] != 16 ||
        info.strides[0] != 16 * py::ssize_t(width))
        throw std::invalid_argument("expected a C-contiguous float buffer of shape (height, width, 4)");
    return static_cast<float*>(info.ptr);
}

void check(bool ok, const oiio::ImageBuf& buf, const char* what) {
    if (ok) return;
    std::string why = buf.geterror();
    throw std::runtime_error(std::string(what) + ": " + (why.empty() ? "OpenImageIO gave no reason" : why));
}

}  // namespace

PYBIND11_MODULE(_gouache_oiio, m) {
    m.doc() = "gouache's bridge to OpenImageIO ImageBufs (used by gouache.Graph.set_image and Renderer.read_imagebuf)";
    py::module_::import("OpenImageIO");  // registers ImageBuf with pybind11 before any call converts one

    m.def("size", [](const oiio::ImageBuf& buf) {
        const oiio::ROI r = buf.roi();
        if (buf.deep()) throw std::invalid_argument("deep images are not supported");
        if (r.depth() > 1) throw std::invalid_argument("volume images (depth > 1) are not supported");
        return std::make_pair(r.width(), r.height());
    });

    // The data window's channels 0-3 into dst as RGBA; 3 channels: alpha 1; 1: grey; 2: grey and alpha.
    m.def("read_rgba", [](const oiio::ImageBuf& buf, py::buffer dst) {
        const oiio::ROI roi = buf.roi();
        py::buffer_info info = dst.request(/*writable=*/true);
        float* d = rgbaBuffer(info, roi.width(), roi.height());
        const int channels = buf.nchannels();
        if (channels < 1) throw std::invalid_argument("the ImageBuf has no channels");
        const std::size_t n = std::size_t(roi.width()) * std::size_t(roi.height());
        const oiio::stride_t x = 4 * sizeof(float), y = x * roi.width();
        py::gil_scoped_release release;  // a lazily read file decodes here
        auto take = [&](int first, int end, float* to) {
            oiio::ROI r = roi;
            r.chbegin = first;
            r.chend = end;
            check(buf.get_pixels(r, oiio::TypeFloat, to, x, y), buf, "reading the ImageBuf's pixels");
        };
        if (channels >= 3) {
            take(0, std::min(channels, 4), d);
            if (channels == 3)
                for (std::size_t i = 0; i < n; ++i) d[4 * i + 3] = 1.0f;
            return;
        }
        take(0, 1, d);
        if (channels == 2) take(1, 2, d + 3);
        for (std::size_t i = 0; i < n; ++i) {
            d[4 * i + 1] = d[4 * i + 2] = d[4 * i];
            if (channels == 1) d[4 * i + 3] = 1.0f;
        }
    });

    // A new float RGBA ImageBuf holding src (height, width, 4).
    m.def("imagebuf_from_rgba", [](py::buffer src) {
        py::buffer_info info = src.request();
        if (info.ndim != 3)
            throw std::invalid_argument("expected a C-contiguous float buffer of shape (height, width, 4)");
        const int h = int(info.shape[0]), w = int(info.shape[1]);
        const float* s = rgbaBuffer(info, w, h);
        oiio::ImageSpec spec(w, h, 4, oiio::TypeFloat);  // channels R, G, B, A; alpha_channel 3
        oiio::ImageBuf buf(spec);
        check(buf.set_pixels(buf.roi(), oiio::TypeFloat, s), buf, "filling the ImageBuf");
        return buf;
    });
}
