// A backend that runs nothing: textures are numbers, passes are counted and their labels kept,
// downloads are zeros. Graph logic (plans, regions, fusion, caching, the evaluator's bookkeeping)
// runs against it without a GL context, in the tests and for any tool that wants the plan's
// passes without a GPU. Its live and peak figures follow the same rules as the GL pool's.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "gpu/Backend.h"

namespace gouache::gpu {

class NullBackend final : public Backend {
public:
    std::string describe() const override { return "null backend"; }
    Result<TextureRef> acquireTexture(Size size, Format format) override;
    void releaseTexture(TextureRef texture) override;
    bool placesRegions() const override { return true; }
    Status upload(TextureRef, const ImageF&) override {
        ++stats_.uploads;
        return {};
    }
    Result<ImageF> download(TextureRef t) override {
        ++stats_.downloads;
        return ImageF(t.storedSize().width, t.storedSize().height);  // the stored pixels, as GL gives them
    }
    Status runPass(const PassDesc& pass) override {
        ++stats_.passes;
        labels.push_back(pass.label);
        return {};
    }
    Status runCompute(const ComputeDesc& compute) override {
        ++stats_.computeDispatches;
        computeLabels.push_back(compute.label);
        return {};
    }
    BackendStats stats() const override { return stats_; }
    void resetPeaks() override {
        stats_.peakLiveTextures = stats_.liveTextures;
        stats_.peakLiveBytes = stats_.liveBytes;
    }
    std::vector<std::string> labels;         // every pass run, in order
    std::vector<std::string> computeLabels;  // every compute dispatch, in order (not in `labels`)

private:
    BackendStats stats_;
    std::uint32_t next_ = 1;
    std::vector<TextureRef> free_;
};

}  // namespace gouache::gpu
