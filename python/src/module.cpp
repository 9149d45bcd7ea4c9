// pybind11 binding of libturb: a thin layer. Validation of Python types and
// shapes happens in the pure-Python package (python/turb); the C library
// validates values and its status codes become exceptions here. The GIL is
// released around device work.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <atomic>
#include <climits>
#include <cmath>
#include <limits>
#include <memory>
#include <condition_variable>
#include <mutex>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

extern "C" {
#include "plan/param_names.h"
#include "turb.h"
}

namespace py = pybind11;

namespace {

struct turb_exception {
    int status;
    std::string message;
};

void check(turb_status st)
{
    if (st != TURB_OK) throw turb_exception{(int)st, turb_last_error()};
}

using darray = py::array_t<double, py::array::c_style | py::array::forcecast>;

// An (h, w, c) float32 array starting on a page: on CPU devices libturb renders
// straight into such memory (zero copy, libturb/src/plan/render.c) where numpy's own
// 16-byte alignment would make it read the frame back instead.
py::array_t<float> page_aligned(py::ssize_t h, py::ssize_t w, py::ssize_t c)
{
    size_t bytes = (size_t)h * (size_t)w * (size_t)c * sizeof(float);
    void *p = std::aligned_alloc(4096, (bytes + 4095) / 4096 * 4096 + (bytes == 0 ? 4096 : 0));
    if (!p) throw std::bad_alloc();
    py::capsule owner(p, [](void *q) { std::free(q); });
    return py::array_t<float>({h, w, c}, static_cast<float *>(p), owner);
}

darray gamma_v(darray q)
{
    darray out(q.request().shape);
    const double *in = q.data();
    double *o = out.mutable_data();
    for (py::ssize_t i = 0; i < q.size(); ++i) check(turb_gamma(in[i], &o[i]));
    return out;
}

py::tuple correlation_v(darray eta, double rho, int geometry, py::object profile)
{
    darray bp(eta.request().shape), bq(eta.request().shape);
    const double *e = eta.data();
    double *p = bp.mutable_data(), *q = bq.mutable_data();
    size_t n = (size_t)eta.size();
    std::vector<double> prof;
    if (!profile.is_none()) prof = profile.cast<std::vector<double>>();
    turb_status st;
    {
        py::gil_scoped_release nogil;
        st = turb_correlation_geom((turb_geometry)geometry, rho, prof.empty() ? nullptr : prof.data(),
                                   (int)prof.size(), n, e, p, q);
    }
    check(st);
    return py::make_tuple(bp, bq);
}

py::tuple correlation_rytov_v(darray eta, double rho, double q, py::object profile)
{
    darray bp(eta.request().shape), bq(eta.request().shape);
    const double *e = eta.data();
    double *p = bp.mutable_data(), *o = bq.mutable_data();
    std::vector<double> prof;
    if (!profile.is_none()) prof = profile.cast<std::vector<double>>();
    turb_status st;
    {
        py::gil_scoped_release nogil;
        st = turb_correlation_rytov(rho, q, prof.empty() ? nullptr : prof.data(), (int)prof.size(),
                                    (size_t)eta.size(), e, p, o);
    }
    check(st);
    return py::make_tuple(bp, bq);
}

darray spectrum_rytov_v(darray k, double rho, double q, double f_theta_d_px)
{
    darray out(k.request().shape);
    const double *kk = k.data();
    double *o = out.mutable_data();
    turb_status st;
    {
        py::gil_scoped_release nogil;
        st = turb_spectrum_rytov(rho, q, f_theta_d_px, (size_t)k.size(), kk, o);
    }
    check(st);
    return out;
}

darray spectrum_v(darray k, double rho, double f_theta_d_px, int geometry)
{
    darray out(k.request().shape);
    const double *kk = k.data();
    double *o = out.mutable_data();
    turb_status st;
    {
        py::gil_scoped_release nogil;
        st = turb_spectrum_geom((turb_geometry)geometry, rho, f_theta_d_px, (size_t)k.size(), kk, o);
    }
    check(st);
    return out;
}

class CorrelationTable {
  public:
    CorrelationTable(double rho, double eta_max, double tolerance, py::object profile, int geometry, double q)
    {
        std::vector<double> prof;
        if (!profile.is_none()) prof = profile.cast<std::vector<double>>();
        turb_status st;
        {
            py::gil_scoped_release nogil;
            if (std::isinf(q) && q > 0)
                st = turb_correlation_table_create_geom((turb_geometry)geometry, rho, prof.empty() ? nullptr : prof.data(),
                                                        (int)prof.size(), eta_max, tolerance, &t_);
            else // the Rytov near-object filter (spherical geometry; the Python layer checks geometry)
                st = turb_correlation_table_create_rytov(rho, q, prof.empty() ? nullptr : prof.data(),
                                                         (int)prof.size(), eta_max, tolerance, &t_);
        }
        check(st);
        check(turb_correlation_table_info_get(t_, &info_));
    }
    ~CorrelationTable() { turb_correlation_table_destroy(t_); }
    CorrelationTable(const CorrelationTable &) = delete;
    CorrelationTable &operator=(const CorrelationTable &) = delete;

    py::tuple eval(darray eta)
    {
        darray bp(eta.request().shape), bq(eta.request().shape);
        check(turb_correlation_table_eval(t_, (size_t)eta.size(), eta.data(), bp.mutable_data(),
                                          bq.mutable_data()));
        return py::make_tuple(bp, bq);
    }
    const turb_correlation_table_info &info() const { return info_; }

  private:
    turb_correlation_table *t_ = nullptr;
    turb_correlation_table_info info_{};
};

// turb_params <-> dict through the one list of names (libturb/src/plan/param_names.h).
turb_params params_from_dict(const py::dict &d, std::vector<double> &profile_storage)
{
    turb_params p;
    turb_params_default(&p);
    auto get = [&](const char *k, double &dst) {
        if (d.contains(k) && !d[k].is_none()) dst = d[k].cast<double>();
    };
#define TURB_GET(name) get(#name, p.name);
    TURB_PARAM_INPUTS(TURB_GET)
#undef TURB_GET
    if (d.contains("cn2_profile") && !d["cn2_profile"].is_none()) {
        profile_storage = d["cn2_profile"].cast<std::vector<double>>();
        p.cn2_profile = profile_storage.data();
        p.cn2_profile_len = (int)profile_storage.size();
    }
    return p;
}

py::dict params_to_dict(const turb_params &p)
{
    py::dict d;
#define TURB_PUT(name) d[#name] = p.name;
    TURB_PARAM_INPUTS(TURB_PUT)
    TURB_PARAM_DERIVED(TURB_PUT)
#undef TURB_PUT
    return d;
}

py::tuple param_names(bool derived)
{
    py::list l;
#define TURB_NAME(name) l.append(#name);
    if (derived) {
        TURB_PARAM_DERIVED(TURB_NAME)
    } else {
        TURB_PARAM_INPUTS(TURB_NAME)
    }
#undef TURB_NAME
    return py::tuple(l);
}

class Context {
  public:
    // The options of turb_context_opts (turb.h); None/0/-1 leave a field at its default.
    Context(py::object device, int fftw_threads, int zero_copy, int blur_threads, py::object kernel_dir)
    {
        std::string spec = device.is_none() ? "" : device.cast<std::string>();
        std::string kdir = kernel_dir.is_none() ? "" : kernel_dir.cast<std::string>();
        turb_context_opts o;
        turb_context_opts_default(&o);
        o.device = spec.c_str();
        o.fftw_threads = fftw_threads;
        o.zero_copy = zero_copy;
        o.blur_threads = blur_threads;
        o.kernel_dir = kdir.empty() ? nullptr : kdir.c_str();
        turb_status st;
        {
            py::gil_scoped_release nogil;
            st = turb_context_create_opts(&o, &ctx_);
        }
        check(st);
    }
    static Context *from_cl(uintptr_t context, uintptr_t device, uintptr_t queue)
    {
        turb_context *c = nullptr;
        check(turb_context_from_cl((void *)context, (void *)device, (void *)queue, &c));
        return new Context(c);
    }
    py::tuple cl_handles() const
    {
        void *c, *d, *q;
        check(turb_context_get_cl(ctx_, &c, &d, &q));
        return py::make_tuple((uintptr_t)c, (uintptr_t)d, (uintptr_t)q);
    }
    ~Context() { turb_context_destroy(ctx_); }
    Context(const Context &) = delete;
    Context &operator=(const Context &) = delete;
    explicit Context(turb_context *c) : ctx_(c) {}

    std::string device_name() const { return turb_context_device_name(ctx_); }
    void set_fft(const std::string &name) { check(turb_context_set_fft(ctx_, name.c_str())); }
    std::string fft() const { return turb_context_fft(ctx_); }
    int programs_built() const { return turb_context_programs_built(ctx_); }

    py::array_t<float> gaussian_noise(uint64_t seed, uint64_t stream, size_t n)
    {
        py::array_t<float> out((py::ssize_t)n);
        float *o = out.mutable_data();
        turb_status st;
        {
            py::gil_scoped_release nogil;
            st = turb_gaussian_noise(ctx_, seed, stream, n, o);
        }
        check(st);
        return out;
    }
    turb_context *get() const { return ctx_; }

  private:
    turb_context *ctx_ = nullptr;
};


// ---- Optics of blur (optics.c) ------------------------------------------------
py::dict optics_dict(const turb_optics &o)
{
    py::dict d;
    d["r0"] = o.r0;
    d["d_over_r0"] = o.d_over_r0;
    d["isoplanatic_angle"] = o.theta0;
    d["isoplanatic_angle_px"] = o.theta0_px;
    d["lambda_over_r0_px"] = o.lambda_over_r0_px;
    d["cutoff"] = o.cutoff;
    d["sigma_fried_px"] = o.sigma_fried_px;
    return d;
}

// the planner's spatial scales of the short-exposure PSF (psf_scales.c)
py::dict psf_scales_dict(const turb_psf_scales &c)
{
    py::dict d;
    d["footprint_px"] = c.footprint_px;
    d["decorrelation_px"] = c.decorrelation_px;
    d["pixel_decorrelation_px"] = c.pixel_decorrelation_px;
    d["n_eff"] = c.n_eff;
    d["sharpness_cv"] = c.sharpness_cv;
    d["pixel_sharpness_cv"] = c.pixel_sharpness_cv;
    return d;
}

py::dict optics_v(const py::dict &params)
{
    std::vector<double> storage;
    turb_params p = params_from_dict(params, storage);
    turb_optics o;
    check(turb_optics_derive(&p, &o));
    return optics_dict(o);
}

darray mtf_v(const py::dict &params, int kind, int model, darray nx, darray ny)
{
    std::vector<double> storage;
    turb_params p = params_from_dict(params, storage);
    if (nx.size() != ny.size()) throw py::value_error("mtf: nu_x and nu_y differ in size");
    darray out(nx.request().shape);
    const double *x = nx.data(), *y = ny.data();
    double *o = out.mutable_data();
    size_t n = (size_t)nx.size();
    turb_status st;
    {
        py::gil_scoped_release nogil;
        st = turb_mtf(&p, (turb_mtf_kind)kind, (turb_atmosphere)model, n, x, y, o);
    }
    check(st);
    return out;
}

py::dict blur_choice_v(const py::dict &params, double tolerance, int blur)
{
    std::vector<double> storage;
    turb_params p = params_from_dict(params, storage);
    turb_opts o;
    turb_opts_default(&o);
    o.tolerance = tolerance;
    o.blur = (turb_blur)blur;
    turb_blur_info bi;
    check(turb_blur_choose(&p, &o, &bi));
    py::dict d;
    d["blur"] = (int)bi.blur;
    d["requested"] = (int)bi.requested;
    d["max_deviation"] = bi.max_deviation;
    d["optics"] = optics_dict(bi.optics);
    d["scales"] = psf_scales_dict(bi.scales);
    return d;
}

// Frozen-flow layers (layers.c): rows of (xi_a, xi_b, xi, share, vx, vy, shift_x, shift_y).
darray layers_v(const py::dict &params, int geometry, int n_layers, darray wind, double frame_rate)
{
    std::vector<double> storage;
    turb_params p = params_from_dict(params, storage);
    std::vector<turb_layer> L(n_layers >= 1 && n_layers <= 256 ? (size_t)n_layers : 1); // C names a bad n_layers
    turb_status st;
    {
        py::gil_scoped_release nogil;
        st = turb_layers(&p, (turb_geometry)geometry, n_layers, wind.data(), (int)(wind.size() / 3), frame_rate,
                         L.data());
    }
    check(st);
    darray out({(py::ssize_t)n_layers, (py::ssize_t)8});
    double *o = out.mutable_data();
    for (int j = 0; j < n_layers; j++) {
        const turb_layer &l = L[(size_t)j];
        double row[8] = {l.xi_a, l.xi_b, l.xi, l.share, l.vx, l.vy, l.shift_x, l.shift_y};
        for (int c = 0; c < 8; c++) o[8 * j + c] = row[c];
    }
    return out;
}

py::tuple depth_covariance_v(const py::dict &params, darray r, darray range1, darray range2)
{
    std::vector<double> storage;
    turb_params p = params_from_dict(params, storage);
    size_t n = (size_t)r.size();
    if ((size_t)range1.size() != n || (size_t)range2.size() != n)
        throw py::value_error("depth_covariance: r, range1 and range2 must have the same size");
    darray bp(r.request().shape), bq(r.request().shape);
    double *o1 = bp.mutable_data(), *o2 = bq.mutable_data();
    const double *rr = r.data(), *a = range1.data(), *b = range2.data();
    turb_status st;
    {
        py::gil_scoped_release nogil;
        st = turb_depth_covariance(&p, n, rr, a, b, o1, o2);
    }
    check(st);
    return py::make_tuple(bp, bq);
}

darray depth_spectrum_v(const py::dict &params, darray k, darray range1, darray range2)
{
    std::vector<double> storage;
    turb_params p = params_from_dict(params, storage);
    size_t n = (size_t)k.size();
    if ((size_t)range1.size() != n || (size_t)range2.size() != n)
        throw py::value_error("depth_spectrum: k, range1 and range2 must have the same size");
    darray out(k.request().shape);
    double *o = out.mutable_data();
    const double *kk = k.data(), *a = range1.data(), *b = range2.data();
    turb_status st;
    {
        py::gil_scoped_release nogil;
        st = turb_depth_spectrum(&p, n, kk, a, b, o);
    }
    check(st);
    return out;
}

darray space_time_v(const py::dict &params, int geometry, int n_layers, darray wind, double frame_rate, double boiling,
                    darray dx, darray dy, darray tau)
{
    std::vector<double> storage;
    turb_params p = params_from_dict(params, storage);
    size_t n = (size_t)dx.size();
    darray out({(py::ssize_t)n, (py::ssize_t)2, (py::ssize_t)2});
    double *o = out.mutable_data();
    const double *x = dx.data(), *y = dy.data(), *t = tau.data(), *w = wind.data();
    int nw = (int)(wind.size() / 3);
    turb_status st;
    {
        py::gil_scoped_release nogil;
        st = turb_space_time_correlation(&p, (turb_geometry)geometry, n_layers, w, nw, frame_rate, boiling, n, x, y, t, o);
    }
    check(st);
    return out;
}

// turb.Sensor.as_dict() -> an enabled turb_sensor (ranges are checked in C)
turb_sensor sensor_from_dict(const py::dict &d)
{
    turb_sensor s;
    turb_sensor_default(&s);
    s.enabled = 1;
    s.electrons_per_unit = d["electrons_per_unit"].cast<double>();
    s.full_well = d["full_well"].cast<double>();
    s.gain = d["gain"].cast<double>();
    s.read_noise = d["read_noise"].cast<double>();
    s.dark_current = d["dark_current"].cast<double>();
    s.exposure_time = d["exposure_time"].cast<double>();
    s.adc_bits = d["adc_bits"].cast<int>();
    s.black_level = d["black_level"].cast<double>();
    s.tone = (turb_tone)d["tone"].cast<int>();
    s.gamma = d["gamma"].cast<double>();
    return s;
}

py::dict plan_info_dict(const turb_plan_info &info_)
{
    py::dict d;
    d["height"] = info_.height;
    d["width"] = info_.width;
    d["grid_height"] = info_.grid_height;
    d["grid_width"] = info_.grid_width;
    d["method"] = (int)info_.method;
    d["sigma_px"] = info_.sigma_px;
    d["f_theta_d_px"] = info_.f_theta_d_px;
    d["rho"] = info_.rho;
    d["covariance_error"] = info_.covariance_error;
    d["variance_error"] = info_.variance_error;
    d["clipped_fraction"] = info_.clipped_fraction;
    d["n_waves"] = info_.n_waves;
    d["alias_terms"] = info_.alias_terms;
    d["create_seconds"] = info_.create_seconds;
    d["coarse_spacing"] = info_.coarse_spacing;
    d["coarse_grid"] = info_.coarse_grid;
    d["tier"] = info_.tier;
    d["cross_error"] = info_.cross_error;
    d["kc"] = info_.kc;
    d["k2"] = info_.k2;
    d["margin"] = info_.margin;
    d["alias_rings"] = info_.alias_rings;
    d["wave_lattice_side"] = info_.wave_lattice_side;
    d["wave_lattice_period"] = info_.wave_lattice_period;
    d["coarse_nodes"] = py::make_tuple(info_.coarse_nodes_y, info_.coarse_nodes_x);
    d["fft_backend"] = std::string(info_.fft_backend);
    d["n_layers"] = info_.n_layers;
    d["memory_host"] = info_.memory_host;
    d["memory_device"] = info_.memory_device;
    d["exposure_subframes"] = info_.exposure_subframes;
    d["exposure_frames"] = info_.exposure_frames;
    d["exposure_step_px"] = info_.exposure_step_px;
    d["exposure_change_px"] = info_.exposure_change_px;
    return d;
}

class Plan {
  public:
    Plan(Context &ctx, const py::dict &params, int height, int width, int method, double tolerance, int grid_factor,
         int refine_cells, int refine_sub, bool measure_error, bool profile, int blur, int geometry,
         py::object wind, double frame_rate, int n_layers, double boiling, size_t max_memory, py::object sensor,
         py::object wavelengths, double exposure, double exposure_step, int near_object,
         double blur_basis_tolerance, int blur_convolution, py::object flow_layers, int blur_phases,
         int blur_model)
        : ctx_ref_(py::cast(&ctx))
    {
        std::vector<double> storage;
        turb_params p = params_from_dict(params, storage);
        check(turb_params_derive(&p));
        turb_opts o;
        turb_opts_default(&o);
        o.method = (turb_method)method;
        o.tolerance = tolerance;
        o.grid_factor = grid_factor;
        o.refine_cells = refine_cells;
        o.refine_sub = refine_sub;
        o.measure_error = measure_error ? 1 : 0;
        o.profile = profile ? 1 : 0;
        o.blur = (turb_blur)blur;
        o.geometry = (turb_geometry)geometry;
        o.near_object = (turb_near_object)near_object;
        o.blur_basis_tolerance = blur_basis_tolerance;
        o.blur_convolution = (turb_blur_convolution)blur_convolution;
        o.blur_phases = (turb_blur_phases)blur_phases;
        o.blur_model = (turb_blur_model)blur_model;
        o.max_memory = max_memory;
        std::vector<double> w; // frozen flow: (n, 3) samples (xi, vx, vy), validated in C
        if (!wind.is_none()) {
            auto a = wind.cast<py::array_t<double, py::array::c_style | py::array::forcecast>>();
            w.assign(a.data(), a.data() + a.size());
            o.wind = w.data();
            o.n_wind = (int)(w.size() / 3);
            o.frame_rate = frame_rate;
            o.n_layers = n_layers;
            o.boiling = boiling;
        }
        if (!sensor.is_none()) { // turb.Sensor.as_dict(): every field, validated in C
            o.sensor = sensor_from_dict(sensor.cast<py::dict>());
        }
        std::vector<double> lam; // colour: one wavelength per channel, validated in C
        if (!wavelengths.is_none()) {
            lam = wavelengths.cast<std::vector<double>>();
            o.wavelengths = lam.data();
            o.n_wavelengths = (int)lam.size();
        }
        o.exposure = exposure;
        o.exposure_step = exposure_step;
        std::vector<double> rows; // frozen flow with depth: (n_layers, 4) rows, validated in C
        if (!flow_layers.is_none()) {
            auto a = flow_layers.cast<py::array_t<double, py::array::c_style | py::array::forcecast>>();
            rows.assign(a.data(), a.data() + a.size());
            if (rows.size() != 4 * (size_t)n_layers)
                throw turb_exception{(int)TURB_ERR_INVALID_ARG, "flow_layers: must have n_layers rows of 4 (xi_a, xi_b, "
                                                                "shift_x, shift_y)"};
            o.flow_layers = rows.data();
        }
        turb_status st;
        {
            py::gil_scoped_release nogil;
            st = turb_plan_create(ctx.get(), &p, height, width, &o, &plan_);
        }
        check(st);
        check(turb_plan_info_get(plan_, &info_));
        check(turb_plan_blur_info_get(plan_, &blur_));
    }
    ~Plan() { turb_plan_destroy(plan_); }
    // Lifetime: every call that releases the GIL holds a Lease on the plan; close()
    // marks the plan closed (new calls fail), stops the streams (their sink sees
    // closing_ before it takes the GIL), waits with the GIL released until the last
    // lease is returned, then destroys. Safe from any thread, and more than once.
    void close()
    {
        if (!plan_) return;
        turb_plan *p = plan_;
        plan_ = nullptr;
        closing_.store(true);
        py::gil_scoped_release nogil;
        std::unique_lock<std::mutex> lk(m_);
        idle_.wait(lk, [this] { return users_ == 0; });
        lk.unlock();
        turb_plan_destroy(p);
    }
    bool closed() const { return plan_ == nullptr; }
    class Lease {
      public:
        explicit Lease(Plan &pl) : pl_(pl)
        {
            if (!pl.plan_ || pl.closing_.load())
                throw turb_exception{(int)TURB_ERR_INVALID_ARG, "plan: closed (Simulator.close() was called)"};
            std::lock_guard<std::mutex> g(pl.m_);
            ++pl.users_;
            plan = pl.plan_;
        }
        ~Lease()
        {
            std::lock_guard<std::mutex> g(pl_.m_);
            if (--pl_.users_ == 0) pl_.idle_.notify_all();
        }
        Lease(const Lease &) = delete;
        Lease &operator=(const Lease &) = delete;
        turb_plan *plan;

      private:
        Plan &pl_;
    };
    Plan(const Plan &) = delete;
    Plan &operator=(const Plan &) = delete;

    py::array_t<float> field(uint64_t seed, int64_t index)
    {
        py::array_t<float> out({(py::ssize_t)info_.height, (py::ssize_t)info_.width, (py::ssize_t)2});
        float *o = out.mutable_data();
        turb_status st;
        Lease lease(*this);
        {
            py::gil_scoped_release nogil;
            st = turb_plan_field(lease.plan, seed, index, o);
        }
        check(st);
        return out;
    }
    py::array_t<float> field_at(uint64_t seed, double time)
    {
        py::array_t<float> out({(py::ssize_t)info_.height, (py::ssize_t)info_.width, (py::ssize_t)2});
        float *o = out.mutable_data();
        turb_status st;
        Lease lease(*this);
        {
            py::gil_scoped_release nogil;
            st = turb_plan_field_at(lease.plan, seed, time, o);
        }
        check(st);
        return out;
    }
    py::array_t<float> render(uint64_t seed, int64_t index,
                              py::array_t<float, py::array::c_style | py::array::forcecast> image, int method,
                              int stages)
    {
        if (image.ndim() != 3 || image.shape(0) != info_.height || image.shape(1) != info_.width)
            throw py::value_error("image must have shape (height, width, channels) of the plan");
        int c = (int)image.shape(2);
        py::array_t<float> out = page_aligned(info_.height, info_.width, c);
        const float *in = image.data();
        float *o = out.mutable_data();
        turb_status st;
        Lease lease(*this);
        {
            py::gil_scoped_release nogil;
            st = stages == TURB_RENDER_ALL
                     ? turb_plan_render(lease.plan, seed, index, c, in, (turb_warp_method)method, o)
                     : turb_plan_render_stages(lease.plan, seed, index, c, in, (turb_warp_method)method, stages, o);
        }
        check(st);
        return out;
    }
    // turb_plan_stream with the GIL released; the sink is called with the GIL held
    // and a copy of each frame, and returns False to stop. An exception raised by
    // the sink stops the stream and is re-raised here.
    void stream(uint64_t seed, int64_t start, int64_t count,
                py::array_t<float, py::array::c_style | py::array::forcecast> image, int method, py::function sink)
    {
        if (image.ndim() != 3 || image.shape(0) != info_.height || image.shape(1) != info_.width)
            throw py::value_error("image must have shape (height, width, channels) of the plan");
        struct ctx_t {
            py::function *sink;
            std::exception_ptr error;
            const std::atomic<bool> *closing;
        } c{&sink, nullptr, &closing_};
        auto trampoline = [](void *user, int64_t index, const float *frame, int h, int w, int ch) -> int {
            ctx_t *c = static_cast<ctx_t *>(user);
            if (c->closing->load()) return -1; // close() waits for us: stop before taking the GIL
            py::gil_scoped_acquire gil;
            try {
                py::array_t<float> a({(py::ssize_t)h, (py::ssize_t)w, (py::ssize_t)ch});
                std::memcpy(a.mutable_data(), frame, sizeof(float) * (size_t)h * w * ch);
                py::object go = (*c->sink)(index, a);
                return go.is_none() || go.cast<bool>() ? 0 : -1;
            } catch (...) {
                c->error = std::current_exception();
                return -1;
            }
        };
        int channels = (int)image.shape(2);
        const float *in = image.data();
        turb_status st;
        Lease lease(*this);
        {
            py::gil_scoped_release nogil;
            st = turb_plan_stream(lease.plan, seed, start, count, channels, in, (turb_warp_method)method, trampoline,
                                  &c);
        }
        if (c.error) std::rethrow_exception(c.error);
        if (closing_.load())
            throw turb_exception{(int)TURB_ERR_INVALID_ARG, "plan: closed during the stream (Simulator.close())"};
        if (st == TURB_ERR_IO && std::strstr(turb_last_error(), "sink stopped the stream")) return; // asked to stop
        check(st);
    }
    void field_cl(uint64_t seed, int64_t index, uintptr_t out)
    {
        turb_status st;
        Lease lease(*this);
        {
            py::gil_scoped_release nogil;
            st = turb_plan_field_cl(lease.plan, seed, index, (void *)out);
        }
        check(st);
    }
    void render_cl(uint64_t seed, int64_t index, int channels, uintptr_t image, int method, uintptr_t out)
    {
        turb_status st;
        Lease lease(*this);
        {
            py::gil_scoped_release nogil;
            st = turb_plan_render_cl(lease.plan, seed, index, channels, (void *)image, (turb_warp_method)method, (void *)out);
        }
        check(st);
    }
    py::tuple realised(py::array_t<int, py::array::c_style | py::array::forcecast> lx,
                       py::array_t<int, py::array::c_style | py::array::forcecast> ly)
    {
        darray cp(lx.request().shape), cq(lx.request().shape);
        check(turb_plan_realised_correlation(plan_, (size_t)lx.size(), lx.data(), ly.data(), cp.mutable_data(),
                                             cq.mutable_data()));
        return py::make_tuple(cp, cq);
    }
    py::list flow_layers() const
    {
        std::vector<turb_flow_layer> L(16);
        check(turb_plan_flow_layers(plan_, (int)L.size(), L.data()));
        py::list out;
        for (int j = 0; j < info_.n_layers; ++j) {
            py::dict d;
            const turb_layer &l = L[j].layer;
            d["xi_a"] = l.xi_a, d["xi_b"] = l.xi_b, d["xi"] = l.xi, d["share"] = l.share;
            d["wind"] = py::make_tuple(l.vx, l.vy);
            d["shift_px_per_frame"] = py::make_tuple(l.shift_x, l.shift_y);
            // rigid: the fine part is never renewed (0, as for one screen for ever); a window serves epoch_frames
            d["screen_life_frames"] = L[j].rigid ? 0 : 2 * L[j].epoch_frames;
            d["rigid"] = (bool)L[j].rigid;
            if (L[j].rigid)
                d["window_frames"] = L[j].epoch_frames, d["reach_px"] = L[j].reach_px,
                d["rigid_noises"] = L[j].rigid_noises;
                d["alias_groups"] = L[j].alias_pairs;
                d["alias_rest"] = L[j].alias_rest;
            d["epoch_frames"] = L[j].epoch_frames;
            d["wrap_limited"] = (bool)L[j].wrap_limited;
            d["epoch_frames_coarse"] = L[j].epoch_frames_coarse;
            d["screen_life_frames_coarse"] = 2 * L[j].epoch_frames_coarse;
            d["wrap_limited_coarse"] = (bool)L[j].wrap_limited_coarse;
            out.append(d);
        }
        return out;
    }

    // (realised, theory), each (n, 2, 2), at integer lags and frame lags dt (C checks the ranges)
    py::tuple space_time(py::array_t<int, py::array::c_style | py::array::forcecast> lx,
                         py::array_t<int, py::array::c_style | py::array::forcecast> ly,
                         py::array_t<int64_t, py::array::c_style | py::array::forcecast> dt, bool realised)
    {
        size_t n = (size_t)lx.size();
        if ((size_t)ly.size() != n || (size_t)dt.size() != n) throw py::value_error("lag_x, lag_y, dt: lengths differ");
        py::array_t<double> r({(py::ssize_t)n, (py::ssize_t)2, (py::ssize_t)2});
        py::array_t<double> t({(py::ssize_t)n, (py::ssize_t)2, (py::ssize_t)2});
        Lease lease(*this);
        const turb_plan *pl = lease.plan;
        double *rp = realised ? r.mutable_data() : nullptr, *tp = t.mutable_data();
        turb_status st;
        {
            py::gil_scoped_release nogil;
            st = turb_plan_space_time_correlation(pl, n, lx.data(), ly.data(), dt.data(), rp, tp);
        }
        check(st);
        return py::make_tuple(realised ? py::object(r) : py::object(py::none()), t);
    }

    py::dict info() const { return plan_info_dict(info_); }
    py::dict blur_info() const
    {
        py::dict d;
        d["blur"] = (int)blur_.blur;
        d["requested"] = (int)blur_.requested;
        d["grid_height"] = blur_.grid_height;
        d["grid_width"] = blur_.grid_width;
        d["pad_y"] = blur_.pad_y;
        d["pad_x"] = blur_.pad_x;
        d["max_deviation"] = blur_.max_deviation;
        d["tail_mass"] = blur_.tail_mass;
        d["dropped_otf"] = blur_.dropped_otf;
        d["optics"] = optics_dict(blur_.optics);
        d["scales"] = psf_scales_dict(blur_.scales);
        d["model"] = blur_.model == TURB_BLUR_MODEL_FIELD ? "field" : "physical";
        if (blur_.blur == TURB_BLUR_RANDOM && blur_.model == TURB_BLUR_MODEL_FIELD) {
            py::dict f; // the breathing field (blur_field.c)
            f["layers"] = blur_.field.layers;
            f["radius"] = blur_.field.radius;
            f["grid"] = py::make_tuple(blur_.field.grid_height, blur_.field.grid_width);
            f["sigma"] = blur_.field.sigma;
            f["gain"] = blur_.field.gain;
            f["corr"] = py::make_tuple(blur_.field.corr[0], blur_.field.corr[1], blur_.field.corr[2]);
            f["corr_frame"] = blur_.field.corr_frame;
            if (!std::isnan(blur_.field.corr_frame_theory)) f["corr_frame_theory"] = blur_.field.corr_frame_theory;
            f["drift_fraction"] = blur_.field.drift_fraction;
            f["epoch_frames"] = blur_.field.epoch_frames;
            if (!std::isnan(blur_.field.corr_lags[0])) {
                f["corr_lags_theory"] = py::make_tuple(blur_.field.corr_lags_theory[0], blur_.field.corr_lags_theory[1],
                                                       blur_.field.corr_lags_theory[2], blur_.field.corr_lags_theory[3]);
                f["corr_lags"] = py::make_tuple(blur_.field.corr_lags[0], blur_.field.corr_lags[1],
                                                blur_.field.corr_lags[2], blur_.field.corr_lags[3]);
            }
            f["kernel_mass"] = blur_.field.kernel_mass;
            d["field"] = f;
        } else if (blur_.blur == TURB_BLUR_RANDOM)
            d["random"] = blur_random_info();
        return d;
    }
    // blur random (blur_random.c): the patch grid, support and pupil sampling
    py::dict blur_random_info() const
    {
        turb_blur_random_info r;
        check(turb_plan_blur_random_info_get(plan_, &r));
        py::dict d;
        d["patches"] = py::make_tuple(r.patches_y, r.patches_x);
        d["spacing"] = py::make_tuple(r.spacing_y, r.spacing_x);
        d["support"] = r.support;
        d["support_mass"] = r.support_mass;
        d["pupil_grid"] = r.pupil_grid;
        d["fft_grid"] = r.fft_grid;
        d["pupil_samples"] = r.pupil_samples;
        d["pupil_dx"] = r.pupil_dx;
        d["oversample"] = r.oversample;
        d["layers"] = r.layers;
        d["screen_side"] = r.screen_side;
        d["correction_max"] = r.correction_max;
        d["layout"] = r.layout == TURB_BLUR_LAYOUT_POOLED ? "pooled" : "patches";
        d["cell_spacing"] = r.cell_spacing;
        d["pixel_shrink"] = r.pixel_shrink;
        d["basis_tolerance"] = r.basis_tolerance;
        d["basis_max"] = r.basis_max;
        d["basis_functions"] = r.basis_functions;
        d["basis_error"] = r.basis_error;
        d["basis_grid"] = py::make_tuple(r.basis_grid_y, r.basis_grid_x);
        auto conv = [](turb_blur_convolution c) {
            return c == TURB_BLUR_CONVOLUTION_BASIS ? "basis" : c == TURB_BLUR_CONVOLUTION_TILES ? "tiles" : "direct";
        };
        d["convolution"] = conv(r.convolution); // the plan's choice (RGB)
        d["last_convolution"] = conv(r.last_convolution);
        d["tiles_grid"] = py::make_tuple(r.tiles_grid_y, r.tiles_grid_x);
        d["exposure_times"] = r.exposure_times;
        d["exposure_phase_step"] = r.exposure_phase_step;
        return d;
    }
    // the breathing field c [H, W] of frame (seed, index) (blur_field.c)
    py::array_t<float> blur_field(uint64_t seed, int64_t index)
    {
        py::array_t<float> out({(py::ssize_t)info_.height, (py::ssize_t)info_.width});
        float *o = out.mutable_data();
        turb_status st;
        Lease lease(*this);
        {
            py::gil_scoped_release nogil;
            st = turb_plan_blur_field(lease.plan, seed, index, o);
        }
        check(st);
        return out;
    }
    // (psfs [py, px, M, M], phases [py, px, B, B], pupil [B, B]) of frame (seed, index)
    py::tuple blur_random_sample(uint64_t seed, int64_t index, bool raw, bool want_psfs, bool want_phases,
                                 bool reference)
    {
        turb_blur_random_info r;
        check(turb_plan_blur_random_info_get(plan_, &r));
        py::ssize_t py_ = r.patches_y, px = r.patches_x, M = r.support, B = r.pupil_grid;
        py::array_t<float> psfs(want_psfs ? std::vector<py::ssize_t>{py_, px, M, M} : std::vector<py::ssize_t>{0});
        py::array_t<float> ph(want_phases ? std::vector<py::ssize_t>{py_, px, B, B} : std::vector<py::ssize_t>{0});
        py::array_t<float> pupil({B, B});
        float *a = want_psfs ? psfs.mutable_data() : nullptr, *b = want_phases ? ph.mutable_data() : nullptr,
              *c = pupil.mutable_data();
        turb_status st;
        Lease lease(*this);
        {
            py::gil_scoped_release nogil;
            // reference: the host's double path for both the PSFs and the phases
            st = turb_plan_blur_random_sample(lease.plan, seed, index, raw ? 1 : 0, reference ? nullptr : a,
                                              reference ? nullptr : b, c);
            if (st == TURB_OK && reference && a) st = turb_plan_blur_random_reference_psfs(lease.plan, seed, index, a);
            if (st == TURB_OK && reference && b)
                st = turb_plan_blur_random_reference_phases(lease.plan, seed, index, raw ? 1 : 0, b);
        }
        check(st);
        return py::make_tuple(psfs, ph, pupil);
    }
    std::string report() const
    {
        std::vector<char> buf(8192); /* the plan's, exposure's, blur's and sensor's reports */
        check(turb_plan_report(plan_, buf.data(), buf.size()));
        return std::string(buf.data());
    }

  private:
    py::object ctx_ref_; // keeps the context alive as long as the plan
    turb_plan *plan_ = nullptr;
    std::atomic<bool> closing_{false};
    std::mutex m_;                   // guards users_
    std::condition_variable idle_;   // users_ reached 0
    int users_ = 0;
    turb_plan_info info_{};
    turb_blur_info blur_{};
};

// ---- OpenEXR (exr.c) --------------------------------------------------------
// array: C-contiguous float32, H x W or H x W x C (the Python layer converts and
// validates; the C library re-validates every value).
using farray = py::array_t<float, py::array::c_style>;

int clamp_int(py::ssize_t v) { return v > INT_MAX ? INT_MAX : (int)v; } // C reports out-of-range

void write_exr_v(const std::string &path, farray a, py::object channels, bool half, int compression, int threads)
{
    if (a.ndim() != 2 && a.ndim() != 3) throw py::value_error("array must have shape (H, W) or (H, W, C)");
    int h = clamp_int(a.shape(0)), w = clamp_int(a.shape(1)), c = a.ndim() == 3 ? clamp_int(a.shape(2)) : 1;
    std::vector<std::string> names;
    std::vector<const char *> ptrs;
    if (!channels.is_none()) {
        names = channels.cast<std::vector<std::string>>();
        if (names.size() != (size_t)c)
            throw py::value_error("channels: " + std::to_string(names.size()) + " names for " +
                                  std::to_string(c) + " channels");
        for (const auto &s : names) ptrs.push_back(s.c_str());
    }
    const float *data = a.data();
    turb_status st;
    {
        py::gil_scoped_release nogil;
        st = turb_write_exr_threads(path.c_str(), h, w, c, data, ptrs.empty() ? nullptr : ptrs.data(),
                                    half ? TURB_EXR_HALF : TURB_EXR_FLOAT, (turb_exr_compression)compression,
                                    threads);
    }
    check(st);
}

py::tuple read_exr_v(const std::string &path)
{
    int h = 0, w = 0, c = 0;
    float *data = nullptr;
    char names[64][64];
    turb_status st;
    {
        py::gil_scoped_release nogil;
        st = turb_read_exr(path.c_str(), &h, &w, &c, &data, names, 64);
    }
    check(st);
    py::capsule owner(data, [](void *p) { turb_free(p); }); // numpy array owns the C buffer
    py::array_t<float> arr({(py::ssize_t)h, (py::ssize_t)w, (py::ssize_t)c}, data, owner);
    py::list nm;
    for (int i = 0; i < c; ++i) {
        PyObject *s = PyUnicode_DecodeUTF8(names[i], (Py_ssize_t)strlen(names[i]), "replace");
        if (!s) throw py::error_already_set();
        nm.append(py::reinterpret_steal<py::str>(s));
    }
    return py::make_tuple(arr, nm);
}

// Image warp (turb_warp). The Python wrapper (turb.warp) has validated dtype,
// shape and finiteness; image arrives as (H, W, C) float32, field as (H, W, 2).
py::array_t<float> warp_v(Context &ctx, py::array_t<float, py::array::c_style | py::array::forcecast> image,
                          py::array_t<float, py::array::c_style | py::array::forcecast> field, int method)
{
    if (image.ndim() != 3 || field.ndim() != 3 || field.shape(0) != image.shape(0) ||
        field.shape(1) != image.shape(1) || field.shape(2) != 2)
        throw py::value_error("warp: image must be (H, W, C) and field (H, W, 2)");
    const py::ssize_t h = image.shape(0), w = image.shape(1), c = image.shape(2);
    if (h > 16384 || w > 16384 || c > 16) throw py::value_error("warp: H, W must be <= 16384 and C <= 16");
    py::array_t<float> out = page_aligned(h, w, c);
    const float *ip = image.data(), *fp = field.data();
    float *op = out.mutable_data();
    turb_status st;
    {
        py::gil_scoped_release nogil;
        st = turb_warp(ctx.get(), (int)h, (int)w, (int)c, ip, fp, (turb_warp_method)method, op);
    }
    check(st);
    return out;
}

} // namespace


// Range planes drawn jointly (turb_depth_plan, docs/depth.md "Joint draw"). Calls hold m_
// with the GIL released; close() waits for them.
class DepthPlan {
  public:
    DepthPlan(Context &ctx, const py::dict &params, int height, int width, double tolerance, bool measure_error,
              bool profile, std::vector<double> ranges)
        : ctx_ref_(py::cast(&ctx)), H_(height), W_(width)
    {
        std::vector<double> storage;
        turb_params p = params_from_dict(params, storage);
        check(turb_params_derive(&p));
        turb_opts o;
        turb_opts_default(&o);
        o.method = TURB_METHOD_EXACT;
        o.geometry = TURB_GEOMETRY_SPHERICAL;
        o.tolerance = tolerance;
        o.measure_error = measure_error ? 1 : 0;
        o.profile = profile ? 1 : 0;
        o.blur = TURB_BLUR_NONE;
        turb_status st;
        {
            py::gil_scoped_release nogil;
            st = turb_depth_plan_create(ctx.get(), &p, height, width, &o, (int)ranges.size(), ranges.data(), &dp_);
        }
        check(st);
        P_ = turb_depth_plan_n_planes(dp_);
    }
    ~DepthPlan() { turb_depth_plan_destroy(dp_); }
    DepthPlan(const DepthPlan &) = delete;
    DepthPlan &operator=(const DepthPlan &) = delete;
    // A device call on the plan: the GIL released, the plan's lock held, a closed plan refused.
    template <class Call> void locked_call(Call call)
    {
        turb_status st;
        {
            py::gil_scoped_release nogil;
            std::lock_guard<std::mutex> g(m_);
            st = dp_ ? call() : TURB_ERR_INVALID_ARG;
        }
        if (!dp_) throw turb_exception{(int)TURB_ERR_INVALID_ARG, "depth plan: closed (Simulator.close() was called)"};
        check(st);
    }
    void close()
    {
        py::gil_scoped_release nogil;
        std::lock_guard<std::mutex> g(m_);
        turb_depth_plan_destroy(dp_);
        dp_ = nullptr;
    }
    py::array_t<float> fields(uint64_t seed, int64_t index)
    {
        py::array_t<float> out({(py::ssize_t)P_, (py::ssize_t)H_, (py::ssize_t)W_, (py::ssize_t)2});
        float *o = out.mutable_data();
        locked_call([&] { return turb_depth_plan_fields(dp_, seed, index, o); });
        return out;
    }
    // turb_depth_plan_set_weights: (P, H, W) float32 per-pixel weights of the planes
    void set_weights(py::array_t<float, py::array::c_style | py::array::forcecast> w)
    {
        if (w.ndim() != 3 || w.shape(0) != P_ || w.shape(1) != H_ || w.shape(2) != W_)
            throw py::value_error("weights must have shape (n_planes, height, width) of the depth plan");
        const float *wp = w.data();
        locked_call([&] { return turb_depth_plan_set_weights(dp_, wp); });
    }
    py::array_t<float> field(uint64_t seed, int64_t index)
    {
        py::array_t<float> out({(py::ssize_t)H_, (py::ssize_t)W_, (py::ssize_t)2});
        float *o = out.mutable_data();
        locked_call([&] { return turb_depth_plan_field(dp_, seed, index, o); });
        return out;
    }
    py::array_t<float> render(uint64_t seed, int64_t index,
                              py::array_t<float, py::array::c_style | py::array::forcecast> image, int method)
    {
        if (image.ndim() != 3 || image.shape(0) != H_ || image.shape(1) != W_)
            throw py::value_error("image must have shape (height, width, channels) of the depth plan");
        int c = (int)image.shape(2);
        py::array_t<float> out = page_aligned(H_, W_, c);
        const float *in = image.data();
        float *o = out.mutable_data();
        locked_call([&] { return turb_depth_plan_render(dp_, seed, index, c, in, (turb_warp_method)method, o); });
        return out;
    }
    const turb_plan *plane(int p) const
    {
        if (!dp_) throw turb_exception{(int)TURB_ERR_INVALID_ARG, "depth plan: closed (Simulator.close() was called)"};
        const turb_plan *pl = nullptr;
        check(turb_depth_plan_plane(dp_, p, &pl));
        return pl;
    }
    py::dict info(int p) const
    {
        turb_plan_info i;
        check(turb_plan_info_get(plane(p), &i));
        return plan_info_dict(i);
    }
    std::string report(int p) const
    {
        std::vector<char> buf(8192); /* the plan's, exposure's, blur's and sensor's reports */
        check(turb_plan_report(plane(p), buf.data(), buf.size()));
        return std::string(buf.data());
    }
    py::array_t<double> coherence(int p, int q, darray k) const
    {
        if (!dp_) throw turb_exception{(int)TURB_ERR_INVALID_ARG, "depth plan: closed (Simulator.close() was called)"};
        py::array_t<double> out(k.size());
        check(turb_depth_plan_coherence(dp_, p, q, (size_t)k.size(), k.data(), out.mutable_data()));
        return out;
    }
    int n_planes() const { return P_; }

  private:
    py::object ctx_ref_;
    turb_depth_plan *dp_ = nullptr;
    int H_, W_, P_ = 0;
    std::mutex m_;
};

// The blend of range planes' fields on the device for plans built apart (turb_depth_blend,
// docs/depth.md "Frozen flow with depth"): the planes are Plan objects (kept alive here), each
// leased for the length of a call, so a closed plane is refused and never freed mid-call.
class DepthBlend {
  public:
    DepthBlend(py::list planes) : planes_ref_(planes)
    {
        for (size_t i = 0; i < planes.size(); ++i) {
            if (!py::isinstance<Plan>(planes[i]))
                throw py::type_error("planes[" + std::to_string(i) + "] must be a _turb.Plan (a Simulator's plan), got " +
                                     std::string(py::str(py::type::of(planes[i]).attr("__name__"))));
            plans_.push_back(&planes[i].cast<Plan &>());
        }
        std::vector<std::unique_ptr<Plan::Lease>> leases;
        std::vector<turb_plan *> raw;
        for (Plan *p : plans_) {
            leases.emplace_back(new Plan::Lease(*p));
            raw.push_back(leases.back()->plan);
        }
        if (!raw.empty()) {
            turb_plan_info info;
            check(turb_plan_info_get(raw[0], &info));
            H_ = info.height, W_ = info.width;
        }
        turb_status st;
        {
            py::gil_scoped_release nogil;
            st = turb_depth_blend_create((int)raw.size(), raw.data(), &b_);
        }
        check(st);
        P_ = (int)raw.size();
    }
    ~DepthBlend() { turb_depth_blend_destroy(b_); }
    DepthBlend(const DepthBlend &) = delete;
    DepthBlend &operator=(const DepthBlend &) = delete;
    template <class Call> void leased_call(Call call)
    {
        std::vector<std::unique_ptr<Plan::Lease>> leases;
        for (Plan *p : plans_) leases.emplace_back(new Plan::Lease(*p)); // a closed plane raises here
        turb_status st;
        {
            py::gil_scoped_release nogil;
            std::lock_guard<std::mutex> g(m_);
            st = b_ ? call() : TURB_ERR_INVALID_ARG;
        }
        if (!b_) throw turb_exception{(int)TURB_ERR_INVALID_ARG, "depth blend: closed (Simulator.close() was called)"};
        check(st);
    }
    void close()
    {
        py::gil_scoped_release nogil;
        std::lock_guard<std::mutex> g(m_);
        turb_depth_blend_destroy(b_);
        b_ = nullptr;
    }
    void set_weights(py::array_t<float, py::array::c_style | py::array::forcecast> w)
    {
        if (w.ndim() != 3 || w.shape(0) != P_ || w.shape(1) != H_ || w.shape(2) != W_)
            throw py::value_error("weights must have shape (n_planes, height, width) of the depth blend");
        const float *wp = w.data();
        leased_call([&] { return turb_depth_blend_set_weights(b_, wp); });
    }
    py::array_t<float> field(uint64_t seed, int64_t index)
    {
        py::array_t<float> out({(py::ssize_t)H_, (py::ssize_t)W_, (py::ssize_t)2});
        float *o = out.mutable_data();
        leased_call([&] { return turb_depth_blend_field(b_, seed, index, o); });
        return out;
    }
    py::array_t<float> render(uint64_t seed, int64_t index,
                              py::array_t<float, py::array::c_style | py::array::forcecast> image, int method)
    {
        if (image.ndim() != 3 || image.shape(0) != H_ || image.shape(1) != W_)
            throw py::value_error("image must have shape (height, width, channels) of the depth blend");
        int c = (int)image.shape(2);
        py::array_t<float> out = page_aligned(H_, W_, c);
        const float *in = image.data();
        float *o = out.mutable_data();
        leased_call([&] { return turb_depth_blend_render(b_, seed, index, c, in, (turb_warp_method)method, o); });
        return out;
    }
    int n_planes() const { return P_; }

  private:
    py::object planes_ref_;
    std::vector<Plan *> plans_;
    turb_depth_blend *b_ = nullptr;
    int H_ = 0, W_ = 0, P_ = 0;
    std::mutex m_;
};

PYBIND11_MODULE(_turb, m)
{
    m.doc() = "Low-level binding of libturb (use the turb package instead).";

    py::register_exception_translator([](std::exception_ptr p) {
        try {
            if (p) std::rethrow_exception(p);
        } catch (const turb_exception &e) {
            py::object raise = py::module_::import("turb._errors").attr("_from_status");
            py::object exc = raise(e.status, e.message);
            PyErr_SetObject(exc.get_type().ptr(), exc.ptr());
        }
    });

    m.attr("VERSION_MAJOR") = TURB_VERSION_MAJOR;
    m.attr("VERSION_MINOR") = TURB_VERSION_MINOR;
    m.attr("VERSION_PATCH") = TURB_VERSION_PATCH;
    m.def("version_string", &turb_version_string);
    m.def("strerror", [](int st) { return std::string(turb_strerror((turb_status)st)); });
    // The status codes by their C names (turb._errors maps them to exceptions).
    py::dict status;
#define TURB_STATUS(name) status[#name] = (int)TURB_##name;
    TURB_STATUS(OK) TURB_STATUS(ERR_INVALID_ARG) TURB_STATUS(ERR_NO_MEMORY) TURB_STATUS(ERR_NO_DEVICE)
    TURB_STATUS(ERR_OPENCL) TURB_STATUS(ERR_BUILD) TURB_STATUS(ERR_FFT) TURB_STATUS(ERR_NUMERIC) TURB_STATUS(ERR_IO)
    TURB_STATUS(ERR_TOO_LARGE) TURB_STATUS(ERR_UNSUPPORTED) TURB_STATUS(ERR_INTERNAL)
#undef TURB_STATUS
    m.attr("STATUS") = status;
    m.attr("STATUS_MAX") = (int)TURB_STATUS_MAX;
    m.attr("IMAGE_MAX") = (double)TURB_IMAGE_MAX;
    m.attr("PARAM_INPUTS") = param_names(false);
    m.attr("PARAM_DERIVED") = param_names(true);
    m.def("sensor_defaults", []() { // turb_sensor_default: the one source of the sensor's defaults
        turb_sensor s;
        turb_sensor_default(&s);
        py::dict d;
        d["electrons_per_unit"] = s.electrons_per_unit;
        d["full_well"] = s.full_well;
        d["gain"] = s.gain;
        d["read_noise"] = s.read_noise;
        d["dark_current"] = s.dark_current;
        d["exposure_time"] = s.exposure_time;
        d["adc_bits"] = s.adc_bits;
        d["black_level"] = s.black_level;
        d["tone"] = (int)s.tone;
        d["gamma"] = s.gamma;
        return d;
    });
    m.def("sensor_check", [](const py::dict &d) { // turb_sensor_check on turb.Sensor.as_dict()
        turb_sensor s = sensor_from_dict(d);
        check(turb_sensor_check(&s));
    });

    m.def("gamma", &gamma_v, py::arg("q"));
    m.def("fresnel_number", [](double D, double lam, double L) {
        double q;
        check(turb_fresnel_number(D, lam, L, &q));
        return q;
    });
    m.def("layers", &layers_v, py::arg("params"), py::arg("geometry"), py::arg("n_layers"), py::arg("wind"),
          py::arg("frame_rate"));
    m.def("space_time_correlation", &space_time_v, py::arg("params"), py::arg("geometry"), py::arg("n_layers"),
          py::arg("wind"), py::arg("frame_rate"), py::arg("boiling"), py::arg("dx"), py::arg("dy"), py::arg("tau"));
    m.def("depth_covariance", &depth_covariance_v, py::arg("params"), py::arg("r"), py::arg("range1"),
          py::arg("range2"));
    m.def("depth_spectrum", &depth_spectrum_v, py::arg("params"), py::arg("k"), py::arg("range1"),
          py::arg("range2"));
    m.def("correlation", &correlation_v, py::arg("eta"), py::arg("rho"), py::arg("geometry") = 0,
          py::arg("profile") = py::none());
    m.def("correlation_rytov", &correlation_rytov_v, py::arg("eta"), py::arg("rho"), py::arg("q"),
          py::arg("profile") = py::none());
    m.def("spectrum_rytov", &spectrum_rytov_v, py::arg("k"), py::arg("rho"), py::arg("q"), py::arg("f_theta_d_px"));
    m.def("spectrum", &spectrum_v, py::arg("k"), py::arg("rho"), py::arg("f_theta_d_px"), py::arg("geometry") = 0);

    py::class_<CorrelationTable>(m, "CorrelationTable")
        .def(py::init<double, double, double, py::object, int, double>(), py::arg("rho"), py::arg("eta_max"),
             py::arg("tolerance"), py::arg("profile"), py::arg("geometry") = 0,
             py::arg("q") = std::numeric_limits<double>::infinity())
        .def("eval", &CorrelationTable::eval)
        .def_property_readonly("rho", [](const CorrelationTable &t) { return t.info().rho; })
        .def_property_readonly("eta_max", [](const CorrelationTable &t) { return t.info().eta_max; })
        .def_property_readonly("n_nodes", [](const CorrelationTable &t) { return t.info().n_nodes; })
        .def_property_readonly("max_error", [](const CorrelationTable &t) { return t.info().max_error; })
        .def_property_readonly("c_inf", [](const CorrelationTable &t) { return t.info().c_inf; });

    m.def("derive", [](const py::dict &d) {
        std::vector<double> storage;
        turb_params p = params_from_dict(d, storage);
        check(turb_params_derive(&p));
        return params_to_dict(p);
    });
    m.def("preset", [](const std::string &name) {
        turb_params p;
        check(turb_params_preset(name.c_str(), &p));
        return params_to_dict(p);
    });

    py::class_<Context>(m, "Context")
        .def(py::init<py::object, int, int, int, py::object>(), py::arg("device"), py::arg("fftw_threads") = 0,
             py::arg("zero_copy") = -1, py::arg("blur_threads") = 0, py::arg("kernel_dir") = py::none())
        .def_property_readonly("device_name", &Context::device_name)
        .def("set_fft", &Context::set_fft, py::arg("backend"))
        .def_property_readonly("fft", &Context::fft)
        .def_property_readonly("programs_built", &Context::programs_built)
        .def_static("from_cl", &Context::from_cl, py::arg("context"), py::arg("device"), py::arg("queue"))
        .def_property_readonly("cl_handles", &Context::cl_handles)
        .def("gaussian_noise", &Context::gaussian_noise, py::arg("seed"), py::arg("stream"), py::arg("n"));

    py::class_<DepthPlan>(m, "DepthPlan")
        .def(py::init<Context &, const py::dict &, int, int, double, bool, bool, std::vector<double>>(), py::arg("ctx"),
             py::arg("params"), py::arg("height"), py::arg("width"), py::arg("tolerance"), py::arg("measure_error"),
             py::arg("profile"), py::arg("ranges"))
        .def("fields", &DepthPlan::fields, py::arg("seed"), py::arg("index"))
        .def("set_weights", &DepthPlan::set_weights, py::arg("weights"))
        .def("field", &DepthPlan::field, py::arg("seed"), py::arg("index"))
        .def("render", &DepthPlan::render, py::arg("seed"), py::arg("index"), py::arg("image"), py::arg("method"))
        .def("info", &DepthPlan::info, py::arg("p"))
        .def("report", &DepthPlan::report, py::arg("p"))
        .def("coherence", &DepthPlan::coherence, py::arg("p"), py::arg("q"), py::arg("k"))
        .def("close", &DepthPlan::close)
        .def_property_readonly("n_planes", &DepthPlan::n_planes);
    py::class_<DepthBlend>(m, "DepthBlend")
        .def(py::init<py::list>(), py::arg("planes"))
        .def("set_weights", &DepthBlend::set_weights, py::arg("weights"))
        .def("field", &DepthBlend::field, py::arg("seed"), py::arg("index"))
        .def("render", &DepthBlend::render, py::arg("seed"), py::arg("index"), py::arg("image"), py::arg("method"))
        .def("close", &DepthBlend::close)
        .def_property_readonly("n_planes", &DepthBlend::n_planes);
    py::class_<Plan>(m, "Plan")
        .def(py::init<Context &, const py::dict &, int, int, int, double, int, int, int, bool, bool, int, int,
                      py::object, double, int, double, size_t, py::object, py::object, double, double, int, double, int,
                      py::object, int, int>(),
             py::arg("ctx"), py::arg("params"), py::arg("height"), py::arg("width"), py::arg("method"),
             py::arg("tolerance"), py::arg("grid_factor"), py::arg("refine_cells"), py::arg("refine_sub"),
             py::arg("measure_error"), py::arg("profile"), py::arg("blur") = (int)TURB_BLUR_NONE,
             py::arg("geometry") = (int)TURB_GEOMETRY_SPHERICAL, py::arg("wind") = py::none(),
             py::arg("frame_rate") = 30.0, py::arg("n_layers") = 0, py::arg("boiling") = 0.0,
             py::arg("max_memory") = (size_t)0, py::arg("sensor") = py::none(), py::arg("wavelengths") = py::none(),
             py::arg("exposure") = 0.0, py::arg("exposure_step") = 0.0, py::arg("near_object") = 0,
             py::arg("blur_basis_tolerance") = 0.0, py::arg("blur_convolution") = 0, py::arg("flow_layers") = py::none(),
             py::arg("blur_phases") = 0, py::arg("blur_model") = 0)
        .def("flow_layers", &Plan::flow_layers)
        .def("space_time", &Plan::space_time, py::arg("lag_x"), py::arg("lag_y"), py::arg("dt"),
             py::arg("realised") = true)
        .def("stream", &Plan::stream, py::arg("seed"), py::arg("start"), py::arg("count"), py::arg("image"),
             py::arg("method"), py::arg("sink"))
        .def_property_readonly("blur_info", &Plan::blur_info)
        .def("blur_field", &Plan::blur_field, py::arg("seed"), py::arg("index"))
        .def("blur_random_sample", &Plan::blur_random_sample, py::arg("seed"), py::arg("index"), py::arg("raw"),
             py::arg("psfs"), py::arg("phases"), py::arg("reference") = false)
        .def("field", &Plan::field, py::arg("seed"), py::arg("index"))
        .def("field_at", &Plan::field_at, py::arg("seed"), py::arg("time"))
        .def("close", &Plan::close)
        .def_property_readonly("closed", &Plan::closed)
        .def("field_cl", &Plan::field_cl)
        .def("render_cl", &Plan::render_cl)
        .def("report", &Plan::report)
        .def("render", &Plan::render, py::arg("seed"), py::arg("index"), py::arg("image"), py::arg("method"),
             py::arg("stages") = (int)TURB_RENDER_ALL)
        .def("realised_correlation", &Plan::realised, py::arg("lag_x"), py::arg("lag_y"))
        .def_property_readonly("info", &Plan::info);

    m.def("optics", &optics_v, py::arg("params"));
    m.def("blur_choice", &blur_choice_v, py::arg("params"), py::arg("tolerance"), py::arg("blur"));
    m.def("mtf", &mtf_v, py::arg("params"), py::arg("kind"), py::arg("model"), py::arg("nu_x"), py::arg("nu_y"));

    m.def("write_exr", &write_exr_v, py::arg("path"), py::arg("array"), py::arg("channels"), py::arg("half"),
          py::arg("compression"), py::arg("threads") = 0);
    m.def("read_exr", &read_exr_v, py::arg("path"));

    m.def("warp", &warp_v, py::arg("ctx"), py::arg("image"), py::arg("field"), py::arg("method"));

    m.def("list_devices", []() {
        char buf[16384];
        check(turb_list_devices(buf, sizeof buf));
        return std::string(buf);
    });
}
