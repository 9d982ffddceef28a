// Images held in memory by the process and named by their content: what the `image` node reads,
// and how an API (the Python module's Graph.set_image) feeds pixels in without a file. The key is
// the content hash with the size, so equal pixels get the same key and the result cache and the
// content hashes of everything downstream work as they do for files.
#pragma once

#include <memory>
#include <string>

#include "core/Image.h"

namespace gouache::memimage {

// Stores premultiplied RGBA (row 0 on top) and returns its key ("<16 hex digits>-WxH"); storing
// the same pixels again returns the same key. Images stay until forget / forgetAll.
std::string put(ImageF image);
std::shared_ptr<const ImageF> find(const std::string& key);  // null when no image has this key
bool forget(const std::string& key);
void forgetAll();

}  // namespace gouache::memimage
