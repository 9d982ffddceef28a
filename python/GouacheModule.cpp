// The `gouache` Python module (pybind11): graphs loaded, built and saved from Python with the
// validation and messages of the C++ API, evaluated on the GPU with the GIL released (one frame,
// or a range with a progress callback), values read back as numpy arrays (H, W, 4) float32, row 0
// on top, or as OpenImageIO ImageBufs (python/OiioInterop.cpp); numpy arrays and ImageBufs in
// through `image` nodes; the node schema and the plan as Python objects. Errors raise
// gouache.Error, whose message starts with the JSON pointer or node id and whose `kind` is the
// error's kind ("invalid graph", "input", ...).
//
//   import gouache
//   g = gouache.load("graphs/noise.json")
//   r = gouache.Renderer()
//   r.evaluate(g, ["blur"])
//   pixels = r.read("blur")          # numpy float32, shape (height, width, 4)
//   r.render(g, range(1, 11), progress=lambda frame, done, total: print(done, "/", total))
//   print(gouache.plan(g).steps)
#include <pybind11/eval.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cstring>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "gpu/GlBackend.h"
#include "graph/Evaluator.h"
#include "graph/Graph.h"
#include "graph/Plan.h"
#include "nodes/Nodes.h"
#include "nodes/imageio/MemoryImage.h"
#include "serialization/GraphJson.h"
#include "serialization/PlanDot.h"

namespace py = pybind11;
using namespace gouache;

namespace {

// gouache.Error, created at import.
PyObject* errorType = nullptr;

[[noreturn]] void raise(const Error& e) {
    py::object err = py::reinterpret_borrow<py::object>(errorType)(e.message);
    err.attr("kind") = errorKindName(e.kind);
    PyErr_SetObject(errorType, err.ptr());
    throw py::error_already_set();
}

void check(const Status& s) {
    if (!s.ok()) raise(s.error());
}

std::string jsonText(const py::handle& value) {
    return py::module_::import("json").attr("dumps")(value).cast<std::string>();
}

py::object fromJsonText(const std::string& text) { return py::module_::import("json").attr("loads")(text); }

// A param value as the Python object its JSON text reads as.
py::object toPython(const ParamValue& v) {
    if (const auto* j = std::get_if<JsonText>(&v)) return fromJsonText(j->text);
    return std::visit(
        [](const auto& x) -> py::object {
            using T = std::decay_t<decltype(x)>;
            if constexpr (std::is_same_v<T, JsonText>) return py::none();
            else return py::cast(x);
        },
        v);
}

PortRef portOf(const std::string& ref) { return PortRef::parse(ref); }

constexpr py::ssize_t kMaxSide = 65536;

// An OpenImageIO.ImageBuf (Debian's python3-openimageio), told by its type's name so that
// importing gouache never loads OpenImageIO.
bool isImageBuf(const py::handle& o) {
    const py::handle t = py::type::handle_of(o);
    return py::str(t.attr("__name__")).cast<std::string>() == "ImageBuf" &&
           py::str(t.attr("__module__")).cast<std::string>() == "OpenImageIO";
}

// The companion module python/OiioInterop.cpp: it links OpenImageIO, which is loaded already
// wherever there is an ImageBuf to pass.
py::object oiioInterop(const std::string& where) {
    // Loaded from gouache's own folder, not by name from sys.path (a stray _gouache_oiio in the
    // working folder must not stand in for it).
    static const char* loader = R"(
import importlib.machinery, importlib.util, os, sys
def load_companion(here):
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        path = os.path.join(here, "_gouache_oiio" + suffix)
        if os.path.isfile(path):
            spec = importlib.util.spec_from_file_location("_gouache_oiio", path)
            module = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(module)
            return module
    raise ImportError("no _gouache_oiio module in " + here)
)";
    static py::object* companion = nullptr;  // never freed: it would outlive the interpreter
    if (companion) return *companion;
    try {
        py::dict scope;
        py::exec(loader, scope);
        const std::string here = py::module_::import("os.path")
                                     .attr("dirname")(py::module_::import("gouache").attr("__file__"))
                                     .cast<std::string>();
        companion = new py::object(scope["load_companion"](here));
        return *companion;
    } catch (py::error_already_set& e) {
        raise(Error(ErrorKind::Usage,
                    where + ": OpenImageIO interop: " + std::string(py::str(e.value())) +
                        " (the module _gouache_oiio is built beside gouache where OpenImageIO is found)"));
    }
}

// A (height, width, 4) float view of RGBA pixels, lent to the companion for one call.
template <class Float>
py::memoryview rgbaView(Float* pixels, int width, int height) {
    const auto w = py::ssize_t(width), h = py::ssize_t(height);
    return py::memoryview::from_buffer(pixels, {h, w, py::ssize_t(4)}, {w * 16, py::ssize_t(16), py::ssize_t(4)});
}

// call(view), then the view released, so that nothing the companion kept can reach the pixels
// once they move or go. `failed`: the companion's error, if it raised. Returns false when
// something still holds the view (BufferError): the caller must then leak the pixels.
bool lendView(py::memoryview& view, const std::function<void()>& call, std::string& failed) {
    try {
        call();
    } catch (py::error_already_set& e) {
        failed = std::string(py::str(e.value()));
    }
    try {
        view.attr("release")();
        return true;
    } catch (py::error_already_set&) {
        return false;
    }
}

// A graph of the built-in node types.
class PyGraph {
public:
    PyGraph() : graph_(std::make_shared<Graph>(builtinNodes())) {}
    explicit PyGraph(Graph g) : graph_(std::make_shared<Graph>(std::move(g))) {}

    static PyGraph load(const std::string& path) {
        GraphLoad loaded = loadGraphFile(path, builtinNodes());
        if (!loaded.ok()) raise(Error(loaded.kind, loaded.message()));
        return PyGraph(std::move(*loaded.graph));
    }
    static PyGraph fromJson(const std::string& text, const std::string& baseDir) {
        GraphLoad loaded = loadGraphString(text, builtinNodes(), baseDir);
        if (!loaded.ok()) raise(Error(loaded.kind, loaded.message()));
        return PyGraph(std::move(*loaded.graph));
    }
    void save(const std::string& path) const { check(saveGraphFile(*graph_, path)); }
    std::string toJson() const { return saveGraphString(*graph_); }

    void addNode(const std::string& type, const std::string& id) { check(graph_->addNode(type, id)); }
    void removeNode(const std::string& id) { check(graph_->removeNode(id)); }
    // Any value the graph file takes: numbers, lists, strings, dicts for JSON params, and
    // {"keys": [[frame, value], ...]} or {"expr": "..."} for animation.
    void set(const std::string& id, const std::string& param, const py::object& value) {
        check(setParamFromJsonText(*graph_, id, param, jsonText(value)));
    }
    py::object get(const std::string& id, const std::string& param) const {
        const Node* n = graph_->findNode(id);
        if (!n) raise(Error(ErrorKind::InvalidGraph, "/nodes/" + id + ": no node '" + id + "'"));
        if (!n->type->findParam(param))
            raise(Error(ErrorKind::InvalidGraph,
                        "/nodes/" + id + "/params/" + param + ": no param '" + param + "' on " + n->type->name));
        return toPython(n->paramSet(graph_->settings().frame).get(param));
    }
    void connect(const std::string& source, const std::string& id, const std::string& port) {
        check(graph_->connect(portOf(source), id, port));
    }
    void disconnect(const std::string& id, const std::string& port) { check(graph_->disconnect(id, port)); }
    void addOutput(const std::string& ref) { graph_->addOutput(portOf(ref)); }
    // Pixels for an `image` node (added when it does not exist): a numpy array (H, W, 4)
    // premultiplied RGBA or (H, W, 3) opaque RGB, row 0 on top, converted to float32, or an
    // OpenImageIO ImageBuf (imageBufPixels); stored by content, so equal pixels are one cache entry.
    std::string setImage(const std::string& id, const py::object& pixels) {
        const std::string where = "/nodes/" + id;
        ImageF img = isImageBuf(pixels) ? imageBufPixels(pixels, where) : arrayPixels(pixels, where);
        const std::string key = memimage::put(std::move(img));
        if (!graph_->findNode(id)) check(graph_->addNode("image", id));
        check(graph_->setParam(id, "key", key));
        return key;
    }
    static ImageF arrayPixels(const py::object& pixels, const std::string& where) {
        auto a = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(pixels);
        if (!a || a.ndim() != 3 || (a.shape(2) != 3 && a.shape(2) != 4) || a.shape(0) < 1 || a.shape(1) < 1 ||
            a.shape(0) > kMaxSide || a.shape(1) > kMaxSide) {
            PyErr_Clear();
            raise(Error(ErrorKind::Usage,
                        where + ": set_image needs an array of shape (height, width, 4) "
                                "or (height, width, 3), at most 65536 on a side, or an OpenImageIO ImageBuf"));
        }
        const int h = int(a.shape(0)), w = int(a.shape(1)), c = int(a.shape(2));
        ImageF img(w, h, ImageF::NoInit{});
        const float* src = a.data();
        for (std::size_t i = 0, n = std::size_t(w) * std::size_t(h); i < n; ++i) {
            float* d = &img.pixels[i * 4];
            for (int k = 0; k < 4; ++k) d[k] = k < c ? src[i * std::size_t(c) + std::size_t(k)] : 1.0f;
        }
        return img;
    }
    // An ImageBuf's data window, converted by OpenImageIO straight into the stored image (one
    // copy, no numpy array between): channels 0-3 as RGBA (premultiplied, as OpenImageIO keeps
    // them); 3 channels are opaque RGB, 1 is grey, 2 grey and alpha.
    static ImageF imageBufPixels(const py::object& buf, const std::string& where) {
        py::object interop = oiioInterop(where);
        std::pair<int, int> size;
        try {
            size = interop.attr("size")(buf).cast<std::pair<int, int>>();
        } catch (py::error_already_set& e) {
            raise(Error(ErrorKind::Input, where + ": set_image: " + std::string(py::str(e.value()))));
        }
        if (size.first < 1 || size.second < 1 || size.first > kMaxSide || size.second > kMaxSide)
            raise(Error(ErrorKind::Usage, where + ": set_image: the ImageBuf is " + std::to_string(size.first) + "x" +
                                              std::to_string(size.second) + "; at most 65536 on a side"));
        auto img = std::make_unique<ImageF>(size.first, size.second, ImageF::NoInit{});
        py::memoryview view = rgbaView(img->pixels.data(), size.first, size.second);
        std::string failed;
        if (!lendView(
                view, [&] { interop.attr("read_rgba")(buf, view); }, failed)) {
            (void)img.release();  // something kept the view: the pixels must outlive it
            raise(Error(ErrorKind::Internal, where + ": set_image: the pixel view was kept past the call"));
        }
        if (!failed.empty()) raise(Error(ErrorKind::Input, where + ": set_image: " + failed));
        return std::move(*img);
    }
    void validate() const {
        const std::vector<Problem> problems = graph_->validate();
        if (problems.empty()) return;
        std::string lines;
        for (const Problem& p : problems) lines += (lines.empty() ? "" : "\n") + p.line();
        raise(Error(ErrorKind::InvalidGraph, lines));
    }
    std::vector<std::string> nodeIds() const {
        std::vector<std::string> ids;
        for (const Node& n : graph_->nodes()) ids.push_back(n.id);
        return ids;
    }
    std::string typeOf(const std::string& id) const {
        const Node* n = graph_->findNode(id);
        if (!n) raise(Error(ErrorKind::InvalidGraph, "/nodes/" + id + ": no node '" + id + "'"));
        return n->type->name;
    }
    Graph& graph() { return *graph_; }
    const Graph& graph() const { return *graph_; }

private:
    std::shared_ptr<Graph> graph_;
};

// The plan as Python objects: what `gouache plan` prints.
struct PyStep {
    std::string node, type;
    std::vector<std::pair<int, int>> outputs;  // (width, height) per output port
    int fusedUnit = -1;                        // index into Plan.fused, -1: not fused
};
struct PySkip {
    std::string node, reason;
};
struct PyPlan {
    std::vector<PyStep> steps;
    std::vector<PySkip> skipped;
    std::vector<std::vector<std::string>> fused;  // node ids of each fused unit, in order
    int peakTextures = 0;
    std::size_t peakBytes = 0;
    std::string dot;  // Graphviz DOT (`gouache plan --dot`)
};

PyPlan planOf(const PyGraph& pg, const std::vector<std::string>& outputs) {
    PlanOptions o;
    o.fuse = o.foldConstants = true;
    for (const auto& r : outputs) o.outputs.push_back(portOf(r));
    auto plan = Plan::build(pg.graph(), o);
    if (!plan.ok()) raise(plan.error());
    const auto& nodes = pg.graph().nodes();
    PyPlan out;
    for (const auto& st : plan->steps) {
        PyStep s{nodes[std::size_t(st.node)].id, nodes[std::size_t(st.node)].type->name, {}, st.fusedUnit};
        for (auto k : st.outputs) s.outputs.emplace_back(plan->value(k)->size.width, plan->value(k)->size.height);
        out.steps.push_back(std::move(s));
    }
    for (const auto& sk : plan->skipped)
        out.skipped.push_back({nodes[std::size_t(sk.node)].id, skipReasonName(sk.reason)});
    for (const auto& u : plan->fused) {
        std::vector<std::string> ids;
        for (int s : u.steps) ids.push_back(nodes[std::size_t(plan->steps[std::size_t(s)].node)].id);
        out.fused.push_back(std::move(ids));
    }
    out.peakTextures = plan->peakLiveTextures;
    out.peakBytes = plan->peakLiveBytes;
    out.dot = planToDot(pg.graph(), *plan);
    return out;
}

// The GPU: one EGL context per process, made on first use and shared by every Renderer (GL
// contexts are per thread; the module runs everything on the calling thread).
gpu::Backend& backend() {
    static std::unique_ptr<gpu::GlBackend> b;
    static std::string why;
    if (!b && why.empty()) {
        auto made = gpu::GlBackend::create();
        if (made.ok()) b = std::move(*made);
        else why = made.geterror();
    }
    if (!b) raise(Error(ErrorKind::Gpu, "GPU: " + why));
    return *b;
}

class Renderer {
public:
    explicit Renderer(std::size_t cacheMiB) {
        EvaluatorOptions o;
        o.cacheBytes = cacheMiB * 1024 * 1024;
        o.foldConstants = true;
        evaluator_ = std::make_unique<Evaluator>(backend(), o);
    }
    void evaluate(PyGraph& pg, const std::vector<std::string>& outputs, std::optional<int> frame) {
        Graph& g = pg.graph();
        if (frame) g.settings().frame = *frame;
        std::vector<PortRef> refs;
        for (const auto& r : outputs) refs.push_back(portOf(r));
        Status st;
        {
            py::gil_scoped_release release;  // the GPU works; other Python threads run
            st = refs.empty() ? evaluator_->evaluate(g) : evaluator_->evaluate(g, refs);
        }
        check(st);
    }
    // The value of a link (node or node.port) of the last evaluation, (H, W, 4) float32, row 0 on top.
    py::array_t<float> read(const std::string& ref) {
        Result<ImageF> img = [&] {
            py::gil_scoped_release release;
            return evaluator_->read(portOf(ref));
        }();
        if (!img.ok()) raise(img.error());
        py::array_t<float> a({img->height, img->width, 4});
        std::memcpy(a.mutable_data(), img->pixels.data(), img->pixels.size() * sizeof(float));
        return a;
    }
    // Frames in order, each as evaluate(frame=f): write nodes write each frame's files (frame
    // patterns expanded) and static branches come from the cache after the first. After each
    // frame, progress(frame, done, total) with the GIL held; a progress that returns a false value
    // (False, 0, numpy.False_; not None) stops
    // the range, one that raises stops it and the exception propagates. Returns the frames rendered.
    std::vector<int> render(PyGraph& pg, const std::vector<int>& frames, const std::vector<std::string>& outputs,
                            const py::object& progress) {
        std::vector<int> done;
        for (int f : frames) {
            evaluate(pg, outputs, f);
            done.push_back(f);
            if (progress.is_none()) continue;
            py::object answer = progress(f, done.size(), frames.size());
            if (answer.is_none()) continue;
            const int truth = PyObject_IsTrue(answer.ptr());  // numpy.False_ stops it too
            if (truth < 0) throw py::error_already_set();
            if (truth == 0) break;
        }
        return done;
    }
    // read() as an OpenImageIO ImageBuf (4 float channels, RGBA): one copy from the read-back.
    py::object readImageBuf(const std::string& ref) {
        py::object interop = oiioInterop(ref);
        auto img = std::make_unique<Result<ImageF>>([&] {
            py::gil_scoped_release release;
            return evaluator_->read(portOf(ref));
        }());
        if (!img->ok()) raise(img->error());
        const ImageF& pixels = **img;
        py::memoryview view = rgbaView(static_cast<const float*>(pixels.pixels.data()), pixels.width, pixels.height);
        py::object out;
        std::string failed;
        if (!lendView(
                view, [&] { out = interop.attr("imagebuf_from_rgba")(view); }, failed)) {
            (void)img.release();  // something kept the view: the pixels must outlive it
            raise(Error(ErrorKind::Internal, ref + ": read_imagebuf: the pixel view was kept past the call"));
        }
        if (!failed.empty()) raise(Error(ErrorKind::Internal, ref + ": read_imagebuf: " + failed));
        return out;
    }
    py::dict stats() const {
        const EvaluationStats& s = evaluator_->lastStats();
        py::dict d;
        d["executed"] = s.executedNodes;
        d["passes"] = s.passes;
        d["cache_hits"] = s.cacheHits;
        d["peak_textures"] = s.peakLiveTextures;
        d["peak_bytes"] = s.peakLiveBytes;
        return d;
    }
    std::map<std::string, int> executionCounts() const { return evaluator_->executionCounts(); }

private:
    std::unique_ptr<Evaluator> evaluator_;
};

py::list nodeSchema() {
    py::list types;
    for (const NodeType* t : builtinNodes().all()) {
        py::dict d;
        d["name"] = t->name;
        d["family"] = t->family;
        d["description"] = t->description;
        py::list inputs, params;
        for (const auto& p : t->inputs) {
            py::dict i;
            i["name"] = p.name;
            i["optional"] = p.optional;
            i["description"] = p.description;
            inputs.append(i);
        }
        for (const auto& p : t->params) {
            py::dict q;
            q["name"] = p.name;
            q["type"] = paramTypeName(p.type);
            q["default"] = toPython(p.defaultValue);
            q["description"] = p.description;
            if (p.min) q["min"] = *p.min;
            if (p.max) q["max"] = *p.max;
            if (!p.enumValues.empty()) q["values"] = p.enumValues;
            params.append(q);
        }
        d["inputs"] = inputs;
        d["outputs"] = t->outputs;
        d["params"] = params;
        d["tolerance"] = py::make_tuple(t->toleranceFloat, t->toleranceHalf);
        types.append(d);
    }
    return types;
}

}  // namespace

PYBIND11_MODULE(gouache, m) {
    m.doc() = "Gouache: node graphs evaluated on the GPU (see the README's Python section)";
    m.attr("__version__") = GOUACHE_VERSION;
    errorType = PyErr_NewException("gouache.Error", PyExc_RuntimeError, nullptr);
    m.attr("Error") = py::handle(errorType);

    py::class_<PyGraph>(m, "Graph", "a graph of the built-in node types")
        .def(py::init([](int width, int height, const std::string& format) {
                 PyGraph g;
                 g.graph().settings().size = {width, height};
                 if (format == "half") g.graph().settings().format = WorkingFormat::RGBA16F;
                 else if (format == "float") g.graph().settings().format = WorkingFormat::RGBA32F;
                 else raise(Error(ErrorKind::Usage, "working_format: expected half or float, found '" + format + "'"));
                 return g;
             }),
             py::arg("width") = 256, py::arg("height") = 256, py::arg("working_format") = "float")
        .def("add_node", &PyGraph::addNode, py::arg("type"), py::arg("id"))
        .def("remove_node", &PyGraph::removeNode, py::arg("id"))
        .def("set", &PyGraph::set, py::arg("node"), py::arg("param"), py::arg("value"),
             "set a param as the graph file would: a value, or {'keys': [[frame, value], ...]} / {'expr': '...'}")
        .def("get", &PyGraph::get, py::arg("node"), py::arg("param"), "a param's value at the graph's frame")
        .def("connect", &PyGraph::connect, py::arg("source"), py::arg("node"), py::arg("port"),
             "connect source ('node' or 'node.port') to an input port of node")
        .def("disconnect", &PyGraph::disconnect, py::arg("node"), py::arg("port"))
        .def("add_output", &PyGraph::addOutput, py::arg("ref"))
        .def("set_image", &PyGraph::setImage, py::arg("node"), py::arg("pixels"),
             "pixels for an image node (made if missing): numpy (H, W, 4) premultiplied RGBA or (H, W, 3), row 0 "
             "on top, or an OpenImageIO ImageBuf; returns its content key")
        .def("validate", &PyGraph::validate)
        .def("save", &PyGraph::save, py::arg("path"), "write the graph file (atomically)")
        .def("to_json", &PyGraph::toJson, "the canonical graph file text")
        .def("type_of", &PyGraph::typeOf, py::arg("node"))
        .def_property_readonly("nodes", &PyGraph::nodeIds)
        .def_property(
            "size",
            [](const PyGraph& g) {
                return py::make_tuple(g.graph().settings().size.width, g.graph().settings().size.height);
            },
            [](PyGraph& g, std::pair<int, int> s) {
                g.graph().settings().size = {s.first, s.second};
            })
        .def_property(
            "frame", [](const PyGraph& g) { return g.graph().settings().frame; },
            [](PyGraph& g, int f) { g.graph().settings().frame = f; })
        .def_property_readonly("working_format",
                               [](const PyGraph& g) { return std::string(formatName(g.graph().settings().format)); });

    m.def("forget_images", &memimage::forgetAll, "drop every image set_image stored (nodes reading them then fail)");
    m.def("load", &PyGraph::load, py::arg("path"), "load a graph file (relative paths resolve against its folder)");
    m.def("loads", &PyGraph::fromJson, py::arg("text"), py::arg("base_dir") = ".", "load a graph from its JSON text");
    m.def("nodes", &nodeSchema, "every node type: name, family, inputs, outputs, params (type, default, range)");
    py::class_<PyStep>(m, "Step", "one node the plan runs")
        .def_readonly("node", &PyStep::node)
        .def_readonly("type", &PyStep::type)
        .def_readonly("outputs", &PyStep::outputs, "(width, height) of each output port")
        .def_readonly("fused_unit", &PyStep::fusedUnit, "index into Plan.fused; -1: runs alone")
        .def("__repr__", [](const PyStep& s) { return "<Step " + s.node + " (" + s.type + ")>"; });
    py::class_<PySkip>(m, "Skip", "a node the plan does not run, and why")
        .def_readonly("node", &PySkip::node)
        .def_readonly("reason", &PySkip::reason)
        .def("__repr__", [](const PySkip& s) { return "<Skip " + s.node + ": " + s.reason + ">"; });
    py::class_<PyPlan>(m, "Plan", "what a render would run (gouache.plan)")
        .def_readonly("steps", &PyPlan::steps, "the nodes that run, in order")
        .def_readonly("skipped", &PyPlan::skipped, "the nodes that do not, with the reason")
        .def_readonly("fused", &PyPlan::fused, "node ids of each unit run as one generated pass")
        .def_readonly("peak_textures", &PyPlan::peakTextures)
        .def_readonly("peak_bytes", &PyPlan::peakBytes, "texture memory at the plan's peak")
        .def(
            "dot", [](const PyPlan& p) { return p.dot; }, "the picture as Graphviz DOT (gouache plan --dot)")
        .def("__repr__", [](const PyPlan& p) {
            return "<Plan " + std::to_string(p.steps.size()) + " steps, " + std::to_string(p.skipped.size()) +
                   " skipped, peak " + std::to_string(p.peakBytes) + " bytes>";
        });
    m.def("plan", &planOf, py::arg("graph"), py::arg("outputs") = std::vector<std::string>{},
          "what a render would run: steps, skipped (with the reason), fused units, peak_bytes");

    py::class_<Renderer>(m, "Renderer", "evaluates graphs on the GPU (one EGL context per process)")
        .def(py::init<std::size_t>(), py::arg("cache_mib") = 256)
        .def("evaluate", &Renderer::evaluate, py::arg("graph"), py::arg("outputs") = std::vector<std::string>{},
             py::arg("frame") = std::nullopt, "evaluate the outputs (all the graph's when empty); releases the GIL")
        .def("read", &Renderer::read, py::arg("ref"),
             "a link's value from the last evaluation: numpy float32 (height, width, 4), row 0 on top")
        .def("render", &Renderer::render, py::arg("graph"), py::arg("frames"),
             py::arg("outputs") = std::vector<std::string>{}, py::arg("progress") = py::none(),
             "evaluate each frame in order; progress(frame, done, total) after each (False stops); returns the "
             "frames rendered")
        .def("read_imagebuf", &Renderer::readImageBuf, py::arg("ref"),
             "a link's value from the last evaluation as an OpenImageIO ImageBuf (float RGBA)")
        .def_property_readonly(
            "gpu", [](const Renderer&) { return backend().describe(); }, "the EGL platform, renderer and GL version")
        .def("stats", &Renderer::stats)
        .def("execution_counts", &Renderer::executionCounts, "node id -> times it ran in this renderer");
}
